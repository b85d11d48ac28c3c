#!/usr/bin/env bash
# A development CA, the router's certificate and one certificate per host, for zenoh's mutual TLS (not for
# production keys).
#   deploy/tls/make-certs.sh OUT_DIR [--router-name NAME]... router host1 [host2 ...]
#   e.g. make-certs.sh certs --router-name learning.lan --router-name 10.0.0.2 router perception learning robot viewer
# Writes one folder per name, OUT_DIR/<name>/ (ca.pem, <name>.pem, <name>.key): copy only that folder to that host.
# The name "router" gets the ROUTER certificate: serverAuth only (it may answer a TLS connection, never open one as
# a host), its names the router's: DNS:router, localhost, 127.0.0.1 and every --router-name (a DNS name or an IP
# address: what the hosts put in their tls/ROUTER:7447 endpoint; hosts verify it). Every other name gets a HOST
# certificate: clientAuth only (it may connect to the router as that identity, never pose as the router), its one
# name DNS:<host> (the router's access control reads the common name). The CA's key stays in OUT_DIR/ca/ (mode
# 0700), which goes to no host: whoever has it can mint any identity the ACL names.
set -euo pipefail
out=${1:?usage: make-certs.sh OUT_DIR [--router-name NAME]... router HOST...}; shift
router_names="DNS:router,DNS:localhost,IP:127.0.0.1"
hosts=()
while [ $# -gt 0 ]; do
  case "$1" in
    --router-name)
      name=${2:?--router-name needs a DNS name or an IP address}; shift 2
      if [[ "$name" =~ ^[0-9.]+$ || "$name" == *:* ]]; then router_names="$router_names,IP:$name"
      else router_names="$router_names,DNS:$name"; fi ;;
    --router-name=*)
      name=${1#--router-name=}; shift
      if [[ "$name" =~ ^[0-9.]+$ || "$name" == *:* ]]; then router_names="$router_names,IP:$name"
      else router_names="$router_names,DNS:$name"; fi ;;
    -*) echo "make-certs.sh: unknown option $1" >&2; exit 2 ;;
    *) if [[ ! "$1" =~ ^[A-Za-z0-9_.-]{1,64}$ ]]; then echo "make-certs.sh: $1: a name is 1 to 64 letters, digits, _ . -" >&2; exit 2; fi
       hosts+=("$1"); shift ;;
  esac
done
mkdir -p "$out/ca"
chmod 700 "$out/ca"
if [ ! -f "$out/ca/ca.key" ]; then
  openssl req -x509 -newkey rsa:2048 -nodes -days 30 -subj "/CN=demonet-dev-ca" \
    -keyout "$out/ca/ca.key" -out "$out/ca/ca.pem" 2>/dev/null
fi
for host in "${hosts[@]}"; do
  dir="$out/$host"
  mkdir -p "$dir"
  chmod 700 "$dir"
  openssl req -newkey rsa:2048 -nodes -subj "/CN=$host" -keyout "$dir/$host.key" -out "$dir/$host.csr" 2>/dev/null
  if [ "$host" = router ]; then
    printf "subjectAltName=%s\nextendedKeyUsage=serverAuth\nkeyUsage=digitalSignature,keyEncipherment\n" \
      "$router_names" > "$dir/$host.ext"
  else
    printf "subjectAltName=DNS:%s\nextendedKeyUsage=clientAuth\nkeyUsage=digitalSignature\n" "$host" > "$dir/$host.ext"
  fi
  openssl x509 -req -in "$dir/$host.csr" -CA "$out/ca/ca.pem" -CAkey "$out/ca/ca.key" -CAcreateserial -days 30 \
    -extfile "$dir/$host.ext" -out "$dir/$host.pem" 2>/dev/null
  rm "$dir/$host.csr" "$dir/$host.ext"
  cp "$out/ca/ca.pem" "$dir/ca.pem"
done
echo "one folder per name in $out: ${hosts[*]} (the router's names: $router_names; the CA key stays in $out/ca)"
