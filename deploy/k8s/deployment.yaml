# i2p-server on CPU nodes, TLS only with bearer tokens (docs/security.md). Two Secrets, made by the operator:
#   kubectl create secret tls i2p-server-tls --cert=server.pem --key=server.key
#   kubectl create secret generic i2p-server-tokens --from-file=tokens=tokens.txt   # NAME TOKEN lines
# Probes use gRPC's health protocol (grpc.health.v1, Kubernetes >= 1.27 probes natively) on the plaintext
# health-only port 8081 (--health-listen), since Kubernetes' gRPC probes cannot speak TLS; NOT_SERVING during
# warm-up and while draining takes the pod out of the Service. On SIGTERM the server stays NOT_SERVING but
# accepting for drain-grace-s (5 s), then drains for up to drain-timeout-s (30 s, both in the ConfigMap);
# preStop waits 5 s first so that endpoints see the pod leave; the grace period covers all three.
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
      terminationGracePeriodSeconds: 50
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
      containers:
        - name: i2p-server
          image: i2p-server:latest
          imagePullPolicy: IfNotPresent
          args: ["--config", "/etc/i2p/server.ini", "--listen", "0.0.0.0:50051", "--metrics-listen", "0.0.0.0:8002",
                 "--depth-cache", "redis://i2p-redis:6379",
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
            initialDelaySeconds: 30
            periodSeconds: 10
            failureThreshold: 6
          startupProbe:
            grpc:
              port: 8081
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
