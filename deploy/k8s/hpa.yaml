# Scale the CPU Deployment on CPU utilisation (the engines are CPU-bound). With prometheus-adapter installed,
# a Pods metric on i2p_queue_depth (target average 4) reacts earlier; see README "Deploying to a cluster".
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: i2p-server
  labels:
    app.kubernetes.io/name: i2p-server
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: i2p-server
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
  behavior:
    scaleDown:
      stabilizationWindowSeconds: 300
