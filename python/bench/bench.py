"""The cost of a call through Python against the same call in Rust, side by side in one
run: `advect` of 10,000 particles and a mission (`run_mission`), each timed from Python
(conversions, the GIL released and taken back, the DataFrames built) and in Rust (the
library calls the binding makes, nothing else). Fastest of --repeats each.

    python python/bench/bench.py            # after installing the wheel
"""

import argparse
import time

import numpy as np

import driftfleet
from driftfleet import _native


def fastest(f, repeats):
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t)
    return best


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--particles", type=int, default=10_000)
    ap.add_argument("--duration-s", type=float, default=600.0)
    ap.add_argument("--asv-time", default="30min")
    a = ap.parse_args()

    field = driftfleet.field("norkyst:0")
    rng = np.random.default_rng(1)
    seeds = np.column_stack([rng.uniform(50, 720, a.particles), rng.uniform(50, 450, a.particles)])
    py_advect = fastest(lambda: driftfleet.advect(field, seeds, scheme="rk4", dt=5.0, duration=a.duration_s), a.repeats)
    rs_advect = _native.bench_advect_rust(field._native, seeds, 5.0, a.duration_s, a.repeats)

    scenario = driftfleet.Scenario(asv_time=a.asv_time)
    py_mission = fastest(lambda: driftfleet.run_mission(scenario), a.repeats)
    rs_mission = _native.bench_mission_rust(scenario._native, a.repeats)

    steps = int(a.duration_s / 5.0)
    print(f"| call | Python (s) | Rust (s) | Python / Rust |")
    print(f"|---|---|---|---|")
    print(f"| advect {a.particles:,} particles × {steps} steps (rk4, dt 5 s) | {py_advect:.4f} | {rs_advect:.4f} | {py_advect / rs_advect:.3f} |")
    print(f"| run_mission (default scenario, asv_time {a.asv_time}) | {py_mission:.4f} | {rs_mission:.4f} | {py_mission / rs_mission:.3f} |")
    print(f"(fastest of {a.repeats} each)")


if __name__ == "__main__":
    main()
