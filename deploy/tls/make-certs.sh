#!/usr/bin/env bash
# A development CA and one certificate per host, for zenoh's mutual TLS (not for production keys).
#   deploy/tls/make-certs.sh OUT_DIR host1 [host2 ...]      e.g. certs router perception learning robot viewer
# Writes one folder per host, OUT_DIR/<host>/ (ca.pem, <host>.pem, <host>.key): copy only that folder to that
# host. The CA's key stays in OUT_DIR/ca/ (mode 0700), which goes to no host: whoever has it can mint any
# identity the ACL names.
set -euo pipefail
out=${1:?usage: make-certs.sh OUT_DIR HOST...}; shift
mkdir -p "$out/ca"
chmod 700 "$out/ca"
if [ ! -f "$out/ca/ca.key" ]; then
  openssl req -x509 -newkey rsa:2048 -nodes -days 30 -subj "/CN=demonet-dev-ca" \
    -keyout "$out/ca/ca.key" -out "$out/ca/ca.pem" 2>/dev/null
fi
for host in "$@"; do
  dir="$out/$host"
  mkdir -p "$dir"
  chmod 700 "$dir"
  openssl req -newkey rsa:2048 -nodes -subj "/CN=$host" -keyout "$dir/$host.key" -out "$dir/$host.csr" 2>/dev/null
  printf "subjectAltName=DNS:%s,DNS:localhost,IP:127.0.0.1\nextendedKeyUsage=serverAuth,clientAuth\n" "$host" > "$dir/$host.ext"
  openssl x509 -req -in "$dir/$host.csr" -CA "$out/ca/ca.pem" -CAkey "$out/ca/ca.key" -CAcreateserial -days 30 \
    -extfile "$dir/$host.ext" -out "$dir/$host.pem" 2>/dev/null
  rm "$dir/$host.csr" "$dir/$host.ext"
  cp "$out/ca/ca.pem" "$dir/ca.pem"
done
echo "one folder per host in $out: $* (the CA key stays in $out/ca)"
