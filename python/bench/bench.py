"""The cost of a call through Python against the same call in Rust, side by side in one
run: `advect` of 10,000 particles and a mission (`run_mission`), each timed from Python
(conversions, the GIL released and taken back, the DataFrames built) and in Rust (the
library calls the binding makes, nothing else). Fastest of --repeats each, taken in turn.

    python python/bench/bench.py            # after installing the wheel
"""

import argparse
import time

import numpy as np

import driftfleet
from driftfleet import _native


def side_by_side(python_call, rust_call, repeats):
    """The fastest of `repeats` of each, the two taken in turn so that the machine's drift
    (other work, the clock's frequency) falls on both alike."""
    py_best = rs_best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        python_call()
        py_best = min(py_best, time.perf_counter() - t)
        rs_best = min(rs_best, rust_call())
    return py_best, rs_best


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--particles", type=int, default=10_000)
    ap.add_argument("--duration-s", type=float, default=600.0)
    ap.add_argument("--asv-time", default="30min")
    a = ap.parse_args()

    field = driftfleet.field("norkyst:0")
    rng = np.random.default_rng(1)
    seeds = np.column_stack([rng.uniform(50, 720, a.particles), rng.uniform(50, 450, a.particles)])
    py_advect, rs_advect = side_by_side(
        lambda: driftfleet.advect(field, seeds, scheme="rk4", dt=5.0, duration=a.duration_s),
        lambda: _native.bench_advect_rust(field._native, seeds, 5.0, a.duration_s, 1),
        a.repeats,
    )

    scenario = driftfleet.Scenario(asv_time=a.asv_time)
    py_mission, rs_mission = side_by_side(
        lambda: driftfleet.run_mission(scenario),
        lambda: _native.bench_mission_rust(scenario._native, 1),
        a.repeats,
    )

    steps = int(a.duration_s / 5.0)
    print(f"| call | Python (s) | Rust (s) | Python / Rust |")
    print(f"|---|---|---|---|")
    print(f"| advect {a.particles:,} particles × {steps} steps (rk4, dt 5 s) | {py_advect:.4f} | {rs_advect:.4f} | {py_advect / rs_advect:.3f} |")
    print(f"| run_mission (default scenario, asv_time {a.asv_time}) | {py_mission:.4f} | {rs_mission:.4f} | {py_mission / rs_mission:.3f} |")
    print(f"(fastest of {a.repeats} each, Python and Rust in turn)")


if __name__ == "__main__":
    main()
