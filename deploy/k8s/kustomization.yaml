# kubectl apply -k deploy/k8s   (the GPU Deployment is separate: kubectl apply -f deploy/k8s/deployment-gpu.yaml)
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - configmap.yaml
  - redis.yaml
  - deployment.yaml
  - service.yaml
  - hpa.yaml
  - podmonitor.yaml
