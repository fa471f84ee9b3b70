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
    py, rs = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        python_call()
        py.append(time.perf_counter() - t)
        rs.append(rust_call())
    return py, rs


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
    advect_times = side_by_side(
        lambda: driftfleet.advect(field, seeds, scheme="rk4", dt=5.0, duration=a.duration_s),
        lambda: _native.bench_advect_rust(field._native, seeds, 5.0, a.duration_s, 1),
        a.repeats,
    )

    scenario = driftfleet.Scenario(asv_time=a.asv_time)
    mission_times = side_by_side(
        lambda: driftfleet.run_mission(scenario),
        lambda: _native.bench_mission_rust(scenario._native, 1),
        a.repeats,
    )

    steps = int(a.duration_s / 5.0)
    print("| call | Python (s) | Rust (s) | Python / Rust | slowest: Python, Rust (s) |")
    print("|---|---|---|---|---|")
    for name, (py, rs) in (
        (f"advect {a.particles:,} particles × {steps} steps (rk4, dt 5 s)", advect_times),
        (f"run_mission (default scenario, asv_time {a.asv_time})", mission_times),
    ):
        print(f"| {name} | {min(py):.4f} | {min(rs):.4f} | {min(py) / min(rs):.3f} | {max(py):.4f}, {max(rs):.4f} |")
    print(f"(fastest of {a.repeats} each, Python and Rust in turn; the slowest shows the machine's noise)")


if __name__ == "__main__":
    main()
