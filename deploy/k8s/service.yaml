# Headless Service: DNS returns every ready pod's address, so clients balance calls themselves
# (i2p-client --server dns:///i2p-server.<namespace>.svc.cluster.local:50051 spreads them round-robin).
# A ClusterIP Service would pin each long-lived HTTP/2 connection to one pod.
apiVersion: v1
kind: Service
metadata:
  name: i2p-server
  labels:
    app.kubernetes.io/name: i2p-server
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: i2p-server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
    - name: metrics
      port: 8002
      targetPort: metrics
