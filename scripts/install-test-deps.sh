#!/usr/bin/env bash
# Installs what the tests need beyond Rust when it is missing: what the system tests need
# (install-system-test-deps.sh: eclipse-zenoh, iproute2), and libnetcdf-dev (Debian) for
# the `netcdf` feature's import tests.
set -euo pipefail
bash "$(dirname "$0")/install-system-test-deps.sh"
if ! pkg-config --exists netcdf 2>/dev/null; then
  echo "installing libnetcdf-dev (for the netcdf feature's tests)" >&2
  SUDO=""
  [ "$(id -u)" = 0 ] || SUDO="sudo"
  # Another apt-get (an unattended upgrade on a fresh machine) may hold the lock: wait
  # for it, up to 5 minutes, rather than fail.
  $SUDO apt-get -o DPkg::Lock::Timeout=300 update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get -o DPkg::Lock::Timeout=300 install -y -qq libnetcdf-dev pkg-config >/dev/null
fi
