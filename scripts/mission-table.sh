#!/usr/bin/env bash
# The mission table of docs/mission.md: every strategy on NorKyst fields 0, 6, 12, 18, 24
# (seed 1, F_n 15, B_n 90, the defaults), RMSE at 15, 30, 60, 120 min and at the end, as
# Markdown. Extra arguments go to every `driftfleet mission` (e.g. --prior-mean zero).
# Usage: scripts/mission-table.sh [OUT_DIR] [-- MISSION_ARGS...]
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-runs/table}"
shift || true
[ "${1:-}" = "--" ] && shift
cargo build --release --quiet
bin="${CARGO_TARGET_DIR:-target}/release/driftfleet"
for field in 0 6 12 18 24; do
  "$bin" mission --field "norkyst:$field" --strategy all --seed 1 \
    --out "$out/field$field" "$@" >/dev/null
  echo "field $field done" >&2
done
python3 - "$out" "$("$bin" strategies --names)" <<'PY'
import json, sys, pathlib
out = pathlib.Path(sys.argv[1])
strategies = sys.argv[2].split()  # driftfleet's one list (`driftfleet strategies`)
fmt = lambda x: "—" if x is None else f"{x:.3f}"
print("| field | strategy | 15 min | 30 min | 60 min | 120 min | end | end < 30 min |")
print("|---|---|---|---|---|---|---|---|")
means = {s: [] for s in strategies}
for field in [0, 6, 12, 18, 24]:
    for s in strategies:
        j = json.loads((out / f"field{field}" / s / "summary.json").read_text())
        r = [j[f"rmse_at_{m}_min_mps"] for m in (15, 30, 60, 120)]
        end = j["final_rmse_mps"]
        falls = "yes" if r[1] is not None and end < r[1] else "**no**"
        means[s].append(r + [end])
        print(f"| {field} | {s} | " + " | ".join(fmt(x) for x in r) + f" | {fmt(end)} | {falls} |")
print()
print("| strategy (mean of the 5 fields) | 15 min | 30 min | 60 min | 120 min | end |")
print("|---|---|---|---|---|---|")
for s in strategies:
    cols = list(zip(*means[s]))
    mean = lambda c: None if any(x is None for x in c) else sum(c) / len(c)
    print(f"| {s} | " + " | ".join(fmt(mean(c)) for c in cols) + " |")
PY
