#!/usr/bin/env bash
# Runs every test, the netCDF import included, after installing what the tests need
# (scripts/install-test-deps.sh). `.ci/run` runs the same two steps.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-test-deps.sh
if cargo nextest --version >/dev/null 2>&1; then
  cargo nextest run --workspace --all-features --no-fail-fast
else
  cargo test --workspace --all-features
fi
