# The whole stack on one machine: i2p-server, Redis (the shared depth-prior tier), Prometheus (scraping the
# server) and Grafana (Prometheus datasource and the i2p dashboard provisioned). From the repository root:
#   docker compose -f deploy/compose/docker-compose.yml up --build
# gRPC on localhost:50051, metrics on :8002, Prometheus on :9090, Grafana on :3000 (anonymous viewer).
name: i2p
services:
  redis:
    image: redis:7.0-bookworm
    command: ["redis-server", "--save", "", "--appendonly", "no", "--maxmemory", "2gb", "--maxmemory-policy", "allkeys-lru"]
    restart: unless-stopped

  i2p-server:
    build:
      context: ../..
      target: runtime
    image: i2p-server:latest
    command: ["--config", "/etc/i2p/server.ini", "--listen", "0.0.0.0:50051", "--metrics-listen", "0.0.0.0:8002",
              "--depth-cache", "redis://redis:6379"]
    volumes:
      - ../config/server.ini:/etc/i2p/server.ini:ro
    ports:
      - "50051:50051"
      - "8002:8002"
    depends_on:
      - redis
    # SIGTERM: NOT_SERVING for drain-grace-s (5), then the drain (drain-timeout-s = 30, both in server.ini);
    # compose waits this long before SIGKILL.
    stop_grace_period: 40s
    restart: unless-stopped

  prometheus:
    image: prom/prometheus:v2.42.0
    command: ["--config.file=/etc/prometheus/prometheus.yml", "--storage.tsdb.retention.time=7d"]
    volumes:
      - ./prometheus.yml:/etc/prometheus/prometheus.yml:ro
    ports:
      - "9090:9090"
    depends_on:
      - i2p-server

  grafana:
    image: grafana/grafana:10.2.3
    environment:
      GF_AUTH_ANONYMOUS_ENABLED: "true"
      GF_AUTH_ANONYMOUS_ORG_ROLE: Viewer
      GF_DASHBOARDS_DEFAULT_HOME_DASHBOARD_PATH: /var/lib/grafana/dashboards/i2p-dashboard.json
    volumes:
      - ../grafana/provisioning:/etc/grafana/provisioning:ro
      - ../grafana/i2p-dashboard.json:/var/lib/grafana/dashboards/i2p-dashboard.json:ro
    ports:
      - "3000:3000"
    depends_on:
      - prometheus
