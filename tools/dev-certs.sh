#!/usr/bin/env bash
# Development certificates for i2p-server's TLS and mTLS (not for production: keys without a passphrase,
# a throw-away CA). Usage: tools/dev-certs.sh OUT_DIR [EXTRA_DNS_NAME ...]
# Writes into OUT_DIR:
#   ca.pem, ca.key          the CA (clients: --tls-ca ca.pem; server: --tls-client-ca ca.pem for mTLS)
#   server.pem, server.key  the server (--tls-cert / --tls-key), valid for localhost, 127.0.0.1, ::1,
#                           i2p-server, i2p-server.<namespace>.svc names given as extra names
#   client.pem, client.key  a client certificate (i2p-client --tls-cert / --tls-key) with CN i2p-client
# Existing files are replaced. Needs openssl (Debian's package).
set -euo pipefail
out="${1:?usage: tools/dev-certs.sh OUT_DIR [EXTRA_DNS_NAME ...]}"
shift
command -v openssl >/dev/null || { echo "dev-certs: openssl is missing (apt-get install openssl)" >&2; exit 1; }
mkdir -p "$out"
days=825
san="DNS:localhost,DNS:i2p-server,IP:127.0.0.1,IP:::1"
for name in "$@"; do san="$san,DNS:$name"; done

quiet() { "$@" >/dev/null 2>&1 || { echo "dev-certs: failed: $*" >&2; "$@"; exit 1; }; }
quiet openssl req -x509 -newkey rsa:2048 -nodes -sha256 -days "$days" -subj "/CN=i2p development CA" \
  -keyout "$out/ca.key" -out "$out/ca.pem" \
  -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign"

issue() {  # issue NAME CN EXTENDED_KEY_USAGE [SAN]
  local name=$1 cn=$2 eku=$3 alt=${4:-}
  local ext="$out/$name.ext"
  {
    echo "basicConstraints=CA:FALSE"
    echo "keyUsage=critical,digitalSignature,keyEncipherment"
    echo "extendedKeyUsage=$eku"
    [ -n "$alt" ] && echo "subjectAltName=$alt"
  } >"$ext"
  quiet openssl req -newkey rsa:2048 -nodes -sha256 -subj "/CN=$cn" -keyout "$out/$name.key" -out "$out/$name.csr"
  quiet openssl x509 -req -in "$out/$name.csr" -CA "$out/ca.pem" -CAkey "$out/ca.key" -CAcreateserial \
    -days "$days" -sha256 -extfile "$ext" -out "$out/$name.pem"
  rm -f "$out/$name.csr" "$ext"
}
issue server i2p-server serverAuth "$san"
issue client i2p-client clientAuth
rm -f "$out/ca.srl"
chmod 600 "$out"/*.key
echo "dev-certs: wrote $out/{ca,server,client}.{pem,key} (server names: $san)"
