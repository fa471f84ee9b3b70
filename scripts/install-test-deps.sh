#!/usr/bin/env bash
# Installs what the tests need beyond Rust when it is missing: libnetcdf-dev (Debian), for
# the `netcdf` feature's import tests, and eclipse-zenoh for the Python real-drifter peer.
set -euo pipefail
bash "$(dirname "$0")/install-python-deps.sh"
if ! pkg-config --exists netcdf 2>/dev/null; then
  echo "installing libnetcdf-dev (for the netcdf feature's tests)" >&2
  SUDO=""
  [ "$(id -u)" = 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq libnetcdf-dev pkg-config >/dev/null
fi
