# The shared depth-prior tier: one Redis without persistence (the maps can always be uploaded again), LRU within
# 2 GiB, reachable as i2p-redis:6379.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: i2p-redis
  labels:
    app.kubernetes.io/name: i2p-redis
spec:
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: i2p-redis
  template:
    metadata:
      labels:
        app.kubernetes.io/name: i2p-redis
    spec:
      containers:
        - name: redis
          image: redis:7.0-bookworm
          args: ["redis-server", "--save", "", "--appendonly", "no", "--maxmemory", "2gb", "--maxmemory-policy", "allkeys-lru"]
          ports:
            - name: redis
              containerPort: 6379
          resources:
            requests:
              cpu: 500m
              memory: 2560Mi
            limits:
              memory: 3Gi
---
apiVersion: v1
kind: Service
metadata:
  name: i2p-redis
spec:
  selector:
    app.kubernetes.io/name: i2p-redis
  ports:
    - name: redis
      port: 6379
      targetPort: redis
