#!/usr/bin/env bash
# Installs the Python package the example real-drifter peer (deploy/drifter-peer) needs:
# eclipse-zenoh at the version of the zenoh crate driftfleet is built with. The system
# test scenario/cli/tests/real_drifters.rs runs that peer.
set -euo pipefail
want=1.10.2
if ! python3 -c "import zenoh, importlib.metadata as m; assert m.version('eclipse-zenoh') == '$want'" 2>/dev/null; then
  echo "installing eclipse-zenoh==$want (for the Python real-drifter peer's test)" >&2
  python3 -m pip install --quiet --disable-pip-version-check "eclipse-zenoh==$want" 2>&1 | grep -v "Running pip as the 'root' user" || true
  python3 -c "import zenoh" # fail here, not in the test, when the install did not work
fi
