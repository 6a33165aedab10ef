# i2p-server on GPU nodes: one GPU per pod, CUDA lanes (--device cuda:0). It needs the image built with the
# Dockerfile's `gpu` target against a CUDA LibTorch; the CPU image refuses --device cuda:N at start-up with a
# clear message, so this Deployment stays unready until such an image exists (see README "Not there yet").
apiVersion: apps/v1
kind: Deployment
metadata:
  name: i2p-server-gpu
  labels:
    app.kubernetes.io/name: i2p-server
    i2p/variant: gpu
spec:
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: i2p-server
      i2p/variant: gpu
  template:
    metadata:
      labels:
        app.kubernetes.io/name: i2p-server
        i2p/variant: gpu
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8002"
        prometheus.io/path: /metrics
    spec:
      terminationGracePeriodSeconds: 50
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
      tolerations:
        - key: nvidia.com/gpu
          operator: Exists
          effect: NoSchedule
      containers:
        - name: i2p-server
          image: i2p-server:gpu
          imagePullPolicy: IfNotPresent
          args: ["--config", "/etc/i2p/server.ini", "--listen", "0.0.0.0:50051", "--metrics-listen", "0.0.0.0:8002",
                 "--depth-cache", "redis://i2p-redis:6379", "--device", "cuda:0", "--engine", "dpa",
                 "--tls-cert", "/etc/i2p/tls/tls.crt", "--tls-key", "/etc/i2p/tls/tls.key",
                 "--auth-tokens", "/etc/i2p/auth/tokens", "--health-listen", "0.0.0.0:8081"]
          ports:
            - name: grpc
              containerPort: 50051
            - name: metrics
              containerPort: 8002
            - name: health
              containerPort: 8081
          readinessProbe:
            grpc:
              port: 8081
            periodSeconds: 5
            failureThreshold: 2
          livenessProbe:
            grpc:
              port: 8081
            initialDelaySeconds: 60
            periodSeconds: 10
            failureThreshold: 6
          startupProbe:
            grpc:
              port: 8081
            periodSeconds: 5
            failureThreshold: 60
          lifecycle:
            preStop:
              exec:
                command: ["/bin/sleep", "5"]
          resources:
            requests:
              cpu: "4"
              memory: 8Gi
              nvidia.com/gpu: 1
            limits:
              cpu: "8"
              memory: 16Gi
              nvidia.com/gpu: 1
          volumeMounts:
            - name: config
              mountPath: /etc/i2p/server.ini
              subPath: server.ini
              readOnly: true
            - name: tls
              mountPath: /etc/i2p/tls
              readOnly: true
            - name: auth
              mountPath: /etc/i2p/auth
              readOnly: true
      volumes:
        - name: config
          configMap:
            name: i2p-server-config
        - name: tls
          secret:
            secretName: i2p-server-tls      # kubectl create secret tls i2p-server-tls --cert=... --key=...
        - name: auth
          secret:
            secretName: i2p-server-tokens   # kubectl create secret generic i2p-server-tokens --from-file=tokens=...
