#!/usr/bin/env bash
# Runs every test, the netCDF import included, after installing what the tests need
# (scripts/install-test-deps.sh). `.ci/run` runs the same two steps.
set -euo pipefail
cd "$(dirname "$0")/.."
# Zenoh's log stays off in the tests: a RUST_LOG in the environment would have every
# process the system tests start log to stderr. A test that wants it sets it itself.
unset RUST_LOG
bash scripts/install-test-deps.sh
if cargo nextest --version >/dev/null 2>&1; then
  cargo nextest run --workspace --all-features --no-fail-fast
else
  cargo test --workspace --all-features
fi
