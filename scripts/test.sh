#!/usr/bin/env bash
# Runs every test, the netCDF import included. Installs what the tests need first when
# it is missing: libnetcdf-dev (Debian) for the `netcdf` feature.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! pkg-config --exists netcdf 2>/dev/null; then
  echo "installing libnetcdf-dev (for the netcdf feature's tests)" >&2
  SUDO=""
  [ "$(id -u)" = 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq libnetcdf-dev pkg-config >/dev/null
fi

if cargo nextest --version >/dev/null 2>&1; then
  cargo nextest run --workspace --all-features --no-fail-fast
else
  cargo test --workspace --all-features
fi
