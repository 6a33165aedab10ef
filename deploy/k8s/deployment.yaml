# i2p-server on CPU nodes. Readiness and liveness use gRPC's health protocol (grpc.health.v1, Kubernetes >= 1.27
# probes natively): NOT_SERVING during warm-up and while draining takes the pod out of the Service at once.
# SIGTERM drains for up to 30 s (drain-timeout-s in the ConfigMap); preStop waits 5 s first so that clients
# and endpoints see the pod leave before it stops accepting calls; the grace period covers both.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: i2p-server
  labels:
    app.kubernetes.io/name: i2p-server
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: i2p-server
      i2p/variant: cpu  # the HPA averages over these pods only, not the GPU Deployment's
  template:
    metadata:
      labels:
        app.kubernetes.io/name: i2p-server
        i2p/variant: cpu
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8002"
        prometheus.io/path: /metrics
    spec:
      terminationGracePeriodSeconds: 45
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
      containers:
        - name: i2p-server
          image: i2p-server:latest
          imagePullPolicy: IfNotPresent
          args: ["--config", "/etc/i2p/server.ini", "--listen", "0.0.0.0:50051", "--metrics-listen", "0.0.0.0:8002",
                 "--depth-cache", "redis://i2p-redis:6379"]
          ports:
            - name: grpc
              containerPort: 50051
            - name: metrics
              containerPort: 8002
          readinessProbe:
            grpc:
              port: 50051
            periodSeconds: 5
            failureThreshold: 2
          livenessProbe:
            grpc:
              port: 50051
            initialDelaySeconds: 30
            periodSeconds: 10
            failureThreshold: 6
          startupProbe:
            grpc:
              port: 50051
            periodSeconds: 2
            failureThreshold: 60
          lifecycle:
            preStop:
              exec:
                command: ["/bin/sleep", "5"]
          resources:
            requests:
              cpu: "2"
              memory: 2Gi
            limits:
              cpu: "4"
              memory: 4Gi
          volumeMounts:
            - name: config
              mountPath: /etc/i2p
              readOnly: true
      volumes:
        - name: config
          configMap:
            name: i2p-server-config
