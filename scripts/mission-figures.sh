#!/usr/bin/env bash
# The figures of docs/mission.md, made again from the missions they show (NorKyst field 0,
# seed 1, the defaults): the main mission's final state, second decision and tracks; the
# adaptive ASV's final state under each planner, and after its first hour; every
# strategy's RMSE against time under each planner.
# Usage: scripts/mission-figures.sh [RUN_DIR]   (writes docs/figures/*.png)
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-runs/figures}"
cargo build --release --quiet
bin="${CARGO_TARGET_DIR:-target}/release/driftfleet"
fig=docs/figures
"$bin" mission --scenario scenario/paper-default.toml --out "$out/main" >/dev/null
cp "$out/main/final.png" "$fig/final_field0_adaptive_drifters.png"
cp "$out/main/decision_01.png" "$fig/decision_field0_second_deployment.png"
cp "$out/main/tracks.png" "$fig/tracks_field0.png"
for planner in paper variance-drop; do
  name="${planner//-/_}"
  "$bin" mission --field norkyst:0 --strategy adaptive --planner "$planner" --out "$out/adaptive-$planner" >/dev/null
  cp "$out/adaptive-$planner/final.png" "$fig/final_field0_adaptive_$name.png"
  "$bin" mission --field norkyst:0 --strategy adaptive --planner "$planner" --asv-time 1h --out "$out/hour-$planner" >/dev/null
  cp "$out/hour-$planner/final.png" "$fig/first_hour_field0_$name.png"
  "$bin" mission --field norkyst:0 --strategy all --planner "$planner" --out "$out/all-$planner" >/dev/null
  cp "$out/all-$planner/rmse.png" "$fig/rmse_field0_$name.png"
done
echo "wrote $fig/*.png from $out"
