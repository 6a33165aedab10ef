# Prometheus for the compose stack: scrapes i2p-server's /metrics (port 8002) every 5 s.
global:
  scrape_interval: 5s
  evaluation_interval: 5s
scrape_configs:
  - job_name: i2p-server
    metrics_path: /metrics
    static_configs:
      - targets: ["i2p-server:8002"]
