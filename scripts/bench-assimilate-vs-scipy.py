#!/usr/bin/env python3
"""`driftfleet assimilate` (the spectral GP) at 20,000 samples against SciPy's exact dense
posterior on the first 4,000 of the same samples, timed in one run.

The samples are a real mission's (`driftfleet mission` on NorKyst field 18: the adaptive ASV
with 10 drifters living 8 h, seed 1, which delivers more than 20,000), in the order they were
delivered. SciPy: float64 dense Cholesky of K + D (every sample its own noise variance, the
SE kernel at σ² = 0.025, l = 20 m, the sample-mean prior), the posterior mean and variance at
every water cell; one process, the default BLAS threads. driftfleet: the whole command, from
reading the CSV to writing the posterior CSV.

Run: python3 scripts/bench-assimilate-vs-scipy.py [--driftfleet target/release/driftfleet]
(installs numpy and scipy with pip if they are missing).
"""
import argparse
import os
import subprocess
import sys
import tempfile
import time

try:
    import numpy as np
    import scipy.linalg as sl
except ImportError:
    subprocess.check_call([sys.executable, "-m", "pip", "install", "-q", "numpy", "scipy"])
    import numpy as np
    import scipy.linalg as sl

SIGMA2, ELL = 0.025, 20.0


def read_csv(path, columns):
    with open(path) as f:
        header = f.readline().strip().split(",")
    idx = [header.index(c) for c in columns]
    return np.loadtxt(path, delimiter=",", skiprows=1, usecols=idx, ndmin=2)


def scipy_posterior(samples, cells):
    x, y, noise = samples[:, :2], samples[:, 2:4], samples[:, 4]
    mu = y.mean(axis=0)
    d2 = ((x[:, None, :] - x[None, :, :]) ** 2).sum(-1)
    k = SIGMA2 * np.exp(-d2 / (2 * ELL**2))
    k[np.diag_indices_from(k)] += noise
    lower = sl.cholesky(k, lower=True)
    alpha = sl.solve_triangular(lower, y - mu, lower=True)
    d2s = ((x[:, None, :] - cells[None, :, :]) ** 2).sum(-1)
    w = sl.solve_triangular(lower, SIGMA2 * np.exp(-d2s / (2 * ELL**2)), lower=True)
    mean = mu + w.T @ alpha
    var = SIGMA2 - (w * w).sum(axis=0)
    return mean, var


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--driftfleet", default="target/release/driftfleet")
    ap.add_argument("--n", type=int, default=20_000)
    ap.add_argument("--n-scipy", type=int, default=4_000)
    a = ap.parse_args()
    df = a.driftfleet
    with tempfile.TemporaryDirectory() as tmp:
        run = os.path.join(tmp, "mission")
        subprocess.check_call(
            [df, "mission", "--field", "norkyst:18", "--strategy", "adaptive-drifters", "--drifters", "10",
             "--drifter-life", "8h", "--seed", "1", "--out", run],
            stdout=subprocess.DEVNULL,
        )
        with open(os.path.join(run, "samples.csv")) as f:
            lines = f.readlines()
        have = len(lines) - 1
        if have < a.n:
            sys.exit(f"the mission delivered {have} samples, fewer than {a.n}")
        big = os.path.join(tmp, "samples.csv")
        with open(big, "w") as f:
            f.writelines(lines[: a.n + 1])
        subprocess.check_call([df, "field", "export", "norkyst:18", "--out", os.path.join(tmp, "field.csv")],
                              stdout=subprocess.DEVNULL)
        with open(os.path.join(tmp, "field.csv")) as f:
            header = f.readline().strip().split(",")
            ix, iy, iu = header.index("x_m"), header.index("y_m"), header.index("u_mps")
            # Land rows have empty velocities.
            cells = np.array([[float(r[ix]), float(r[iy])] for r in (l.strip().split(",") for l in f) if r[iu]])
        t = time.perf_counter()
        subprocess.check_call([df, "assimilate", "--samples", big, "--grid", "norkyst:18",
                               "--out", os.path.join(tmp, "posterior.csv")], stdout=subprocess.DEVNULL)
        ours = time.perf_counter() - t
        samples = read_csv(big, ["x_m", "y_m", "u_mps", "v_mps", "noise_var"])[: a.n_scipy]
        t = time.perf_counter()
        mean, var = scipy_posterior(samples, cells)
        theirs = time.perf_counter() - t
        print(f"driftfleet assimilate (spectral), {a.n} samples, {len(cells)} water cells: {ours:.2f} s end to end")
        print(f"SciPy exact dense posterior (float64, numpy {np.__version__}, scipy {__import__('scipy').__version__}),"
              f" the first {a.n_scipy} samples: {theirs:.2f} s")
        print(f"driftfleet on {a.n // a.n_scipy}x the samples is {theirs / ours:.1f}x faster")


if __name__ == "__main__":
    main()
