#!/usr/bin/env bash
# A development CA and one certificate per host, for zenoh's mutual TLS (not for production keys).
#   deploy/tls/make-certs.sh OUT_DIR host1 [host2 ...]      e.g. certs router perception learning robot
set -euo pipefail
out=${1:?usage: make-certs.sh OUT_DIR HOST...}; shift
mkdir -p "$out"
openssl req -x509 -newkey rsa:2048 -nodes -days 30 -subj "/CN=demonet-dev-ca" \
  -keyout "$out/ca.key" -out "$out/ca.pem" 2>/dev/null
for host in "$@"; do
  openssl req -newkey rsa:2048 -nodes -subj "/CN=$host" -keyout "$out/$host.key" -out "$out/$host.csr" 2>/dev/null
  printf "subjectAltName=DNS:%s,DNS:localhost,IP:127.0.0.1\nextendedKeyUsage=serverAuth,clientAuth\n" "$host" > "$out/$host.ext"
  openssl x509 -req -in "$out/$host.csr" -CA "$out/ca.pem" -CAkey "$out/ca.key" -CAcreateserial -days 30 \
    -extfile "$out/$host.ext" -out "$out/$host.pem" 2>/dev/null
  rm "$out/$host.csr" "$out/$host.ext"
done
echo "certificates in $out: ca.pem and $*"
