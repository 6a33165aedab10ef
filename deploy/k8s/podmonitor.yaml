# For the Prometheus Operator: scrape every i2p-server pod's metrics port (clusters without the operator use
# the prometheus.io/* annotations on the pod template instead).
apiVersion: monitoring.coreos.com/v1
kind: PodMonitor
metadata:
  name: i2p-server
  labels:
    app.kubernetes.io/name: i2p-server
spec:
  selector:
    matchLabels:
      app.kubernetes.io/name: i2p-server
  podMetricsEndpoints:
    - port: metrics
      path: /metrics
      interval: 15s
