# Grafana datasource provisioning: the compose stack's Prometheus, under the uid the dashboard refers to.
apiVersion: 1
datasources:
  - name: Prometheus
    uid: i2p-prometheus
    type: prometheus
    access: proxy
    url: http://prometheus:9090
    isDefault: true
    jsonData:
      timeInterval: 5s
