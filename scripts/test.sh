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
  # The network-namespace test (ignored by default: it needs root) where it can run.
  if [ "$(id -u)" = 0 ]; then
    cargo nextest run --workspace --all-features --run-ignored only --no-fail-fast
  fi
else
  cargo test --workspace --all-features
  if [ "$(id -u)" = 0 ]; then
    cargo test --workspace --all-features -- --ignored
  fi
fi
# The Python package: its wheel in fresh virtual environments, its tests, OpenDrift's reader.
bash scripts/test-python.sh
