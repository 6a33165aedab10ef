# Grafana dashboard provisioning: loads every dashboard JSON in /var/lib/grafana/dashboards (the i2p one).
apiVersion: 1
providers:
  - name: i2p
    folder: i2p
    type: file
    disableDeletion: true
    options:
      path: /var/lib/grafana/dashboards
