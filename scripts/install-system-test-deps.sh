#!/usr/bin/env bash
# Installs what the system tests (tests/) need beyond Rust, for either feature set:
# eclipse-zenoh for the Python real-drifter peer (install-python-deps.sh), iproute2
# (`ip`, `tc`) for the network-namespace test, which runs as root, and openssl for the
# fleet's certificates (deploy/certs/make-certs.sh) the TLS tests make.
set -euo pipefail
bash "$(dirname "$0")/install-python-deps.sh"
if ! command -v ip >/dev/null 2>&1 || ! command -v tc >/dev/null 2>&1 || ! command -v openssl >/dev/null 2>&1; then
  echo "installing iproute2 (for the network-namespace test) and openssl (for the TLS tests' certificates)" >&2
  SUDO=""
  [ "$(id -u)" = 0 ] || SUDO="sudo"
  # Another apt-get (an unattended upgrade on a fresh machine) may hold the lock: wait
  # for it, up to 5 minutes, rather than fail.
  $SUDO apt-get -o DPkg::Lock::Timeout=300 update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get -o DPkg::Lock::Timeout=300 install -y -qq iproute2 openssl >/dev/null
fi
