# TLS and bearer tokens for the compose stack (docs/security.md), over docker-compose.yml. First make the
# development certificates and a token file (both ignored by git):
#   tools/dev-certs.sh deploy/compose/certs
#   echo "fleet $(head -c 24 /dev/urandom | base64)" > deploy/compose/certs/tokens
# then: docker compose -f deploy/compose/docker-compose.yml -f deploy/compose/docker-compose.tls.yml up --build
# and:  i2p-client info --server localhost:50051 --tls-ca deploy/compose/certs/ca.pem --token-file <the token>
services:
  i2p-server:
    command: ["--config", "/etc/i2p/server.ini", "--listen", "0.0.0.0:50051", "--metrics-listen", "0.0.0.0:8002",
              "--depth-cache", "redis://redis:6379",
              "--tls-cert", "/etc/i2p/tls/server.pem", "--tls-key", "/etc/i2p/tls/server.key",
              "--auth-tokens", "/etc/i2p/tls/tokens", "--health-listen", "0.0.0.0:8081"]
    volumes:
      - ./certs:/etc/i2p/tls:ro
    healthcheck:  # the image's HEALTHCHECK asks port 50051 in plaintext; with TLS, the probe port answers
      test: ["CMD", "/usr/local/bin/i2p-client", "health", "--server", "127.0.0.1:8081", "--timeout-ms", "2000"]
    ports:
      - "8081:8081"
