#!/usr/bin/env bash
# A fleet's certificates for mutual TLS (docs/security.md): one CA, and one certificate per
# identity with the identity as its common name, signed by the CA.
#
#   deploy/certs/make-certs.sh DIR [--host ADDR]... [--days N] NAME...
#   deploy/certs/make-certs.sh certs --host 192.168.50.1 --host 192.168.50.2 \
#       $(driftfleet deploy identities --scenario survey.toml)
#
# DIR gets ca.pem and ca.key (made once: a second run reuses them, so a device's
# certificate is rotated by running this again for its name alone) and NAME.pem and
# NAME.key for each NAME. Every certificate names 127.0.0.1 and localhost, and each
# --host (the routers' WiFi addresses: a client checks the router's certificate names the
# address it dialled). Keep ca.key off the devices: each device needs ca.pem and its own
# pair only.
set -euo pipefail

usage() { echo "usage: $0 DIR [--host ADDR]... [--days N] NAME..." >&2; exit 2; }
[ $# -ge 2 ] || usage
dir=$1; shift
hosts=(127.0.0.1 localhost)
days=365
names=()
while [ $# -gt 0 ]; do
  case "$1" in
    --host) [ $# -ge 2 ] || usage; hosts+=("$2"); shift 2 ;;
    --days) [ $# -ge 2 ] || usage; days=$2; shift 2 ;;
    -*) echo "$0: unknown option $1" >&2; usage ;;
    *) names+=("$1"); shift ;;
  esac
done
[ ${#names[@]} -gt 0 ] || usage
command -v openssl >/dev/null || { echo "$0: needs openssl (apt-get install openssl)" >&2; exit 1; }
for n in "${names[@]}"; do
  [[ "$n" =~ ^[A-Za-z0-9._-]+$ ]] || { echo "$0: identity '$n': expected letters, digits, '.', '_' and '-'" >&2; exit 2; }
done

mkdir -p "$dir"
umask 077
if [ ! -f "$dir/ca.pem" ]; then
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$dir/ca.key" 2>/dev/null
  openssl req -x509 -new -key "$dir/ca.key" -sha256 -days $((days * 5)) \
    -subj "/CN=driftfleet fleet CA" -addext "basicConstraints=critical,CA:TRUE" \
    -addext "keyUsage=critical,keyCertSign,cRLSign" -out "$dir/ca.pem"
  echo "made the fleet's CA: $dir/ca.pem (keep $dir/ca.key safe)"
fi
san=""
for h in "${hosts[@]}"; do
  if [[ "$h" =~ ^[0-9.]+$ || "$h" == *:* ]]; then san+="IP:$h,"; else san+="DNS:$h,"; fi
done
san=${san%,}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for n in "${names[@]}"; do
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$dir/$n.key" 2>/dev/null
  openssl req -new -key "$dir/$n.key" -subj "/CN=$n" -out "$tmp/$n.csr"
  printf 'basicConstraints=CA:FALSE\nkeyUsage=critical,digitalSignature,keyEncipherment\nextendedKeyUsage=serverAuth,clientAuth\nsubjectAltName=%s\n' "$san" > "$tmp/$n.ext"
  openssl x509 -req -in "$tmp/$n.csr" -CA "$dir/ca.pem" -CAkey "$dir/ca.key" -CAcreateserial \
    -days "$days" -sha256 -extfile "$tmp/$n.ext" -out "$dir/$n.pem" 2>/dev/null
  echo "made $dir/$n.pem and $dir/$n.key (CN=$n)"
done
rm -f "$dir/ca.srl"
