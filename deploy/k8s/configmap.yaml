# The server's configuration file (the same text as deploy/config/server.ini; a test checks they agree).
apiVersion: v1
kind: ConfigMap
metadata:
  name: i2p-server-config
  labels:
    app.kubernetes.io/name: i2p-server
data:
  server.ini: |
    # i2p-server configuration for the deployments (compose mounts this file, Kubernetes ships the same text in
    # deploy/k8s/configmap.yaml; a test checks they agree). Keys are the long flag names. Addresses and the shared
    # cache are given on the command line, where each deployment knows them.
    engine = geometric
    protocol = kitti
    max-batch = 8
    max-queue-delay-us = 0
    max-queue = 128
    lanes = 2
    prepare-workers = 2
    depth-cache-mb = 512
    depth-cache-ttl-s = 86400
    max-message-mb = 64
    drain-grace-s = 5
    drain-timeout-s = 30
    log-level = info
