#!/usr/bin/env bash
# The Python package's tests (python/): build the wheel, install it into a fresh virtual
# environment with numpy and pandas only and run python/tests against the CLI; then, in an
# environment of its own with OpenDrift (and so xarray and matplotlib), read an estimate's
# netCDF with OpenDrift and run docs/python.md's examples. The CLI they compare against is
# the netCDF build (`--all-features`; scripts/install-test-deps.sh installs libnetcdf).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
target=${CARGO_TARGET_DIR:-$root/target}
export CARGO_TARGET_DIR=$target
if [ -n "${DRIFTFLEET_PY_WORK:-}" ]; then
  work=$DRIFTFLEET_PY_WORK
  mkdir -p "$work"
else
  # The environments (OpenDrift's is ≈ 1 GB) go when the script ends, pass or fail.
  work=$(mktemp -d)
  trap 'rm -rf "$work"' EXIT
fi

# Debian's python3 makes virtual environments only with python3-venv.
if ! python3 -c "import ensurepip" >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ]; then
    apt-get -o DPkg::Lock::Timeout=300 update -qq && DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=300 install -y -qq python3-venv
  else
    echo "python3 cannot make virtual environments: install python3-venv (apt-get install python3-venv)" >&2
    exit 1
  fi
fi

# The command line as the workspace's tests build it (a no-op after them: the same features).
cargo test --workspace --all-features --no-run -q
export DRIFTFLEET_BIN=$target/debug/driftfleet

# The wheel, built once with maturin from a throwaway environment.
rm -rf "$work/build" "$work/dist" "$work/py" "$work/od"
python3 -m venv "$work/build"
"$work/build/bin/pip" install -q "maturin>=1.7,<2"
# The bindings' lints, as the workspace's (the crate is outside it).
PYO3_PYTHON="$work/build/bin/python" cargo clippy --manifest-path python/Cargo.toml --release -- -D warnings
"$work/build/bin/maturin" build --release -m python/Cargo.toml -i "$work/build/bin/python" -o "$work/dist"
wheel=$(ls "$work"/dist/driftfleet-*.whl)

# numpy and pandas only (the package's own dependencies), then its tests.
python3 -m venv "$work/py"
"$work/py/bin/pip" install -q "$wheel" pytest
(cd "$work" && "$work/py/bin/python" -m pytest -q "$root/python/tests")

# OpenDrift's own environment: its reader on the estimate, and the docs' examples.
python3 -m venv "$work/od"
"$work/od/bin/pip" install -q opendrift pytest "$wheel"
(cd "$work" && "$work/od/bin/python" -m pytest -q -s "$root/python/tests_opendrift")
