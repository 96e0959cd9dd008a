"""Benchmark of the point-cloud metric D_pcl (vpdr.metrics.d_pcl, SciPy cKDTree) vs brute force.

Run from the repository root (prefix with ``nice`` on a shared machine)::

    python benchmarks/bench_metrics.py [--out benchmarks/results/metrics.csv] [--n-gt 30000]
        [--n-pred 10000] [--repeats 3] [--chunk 256]

Issue 6 item 7: the metric time on 3x10^4 x 10^4 point clouds against a brute-force reference,
written here only (chunked exact N x M distances in NumPy, never used by vpdr). Rows (one CSV):
``n_gt, n_pred, method, seconds`` (median over ``--repeats``), ``ratio_vs_brute_force`` (seconds /
brute-force seconds), ``d_pcl`` and ``max_abs_diff`` (|value - brute-force value|, which shows
that both compute the same number). The 1-minute load average is recorded per row: CPU timings
on a shared machine are only comparable at similar load.
"""

from __future__ import annotations

import argparse
import os
import platform

import numpy as np
from _bench import median_time, write_csv  # benchmarks/ is on sys.path when run as a script

from vpdr.metrics import d_pcl


def load_1min() -> float:
    return round(os.getloadavg()[0], 2)


def brute_force_d_pcl(C: np.ndarray, C_hat: np.ndarray, chunk: int = 256) -> float:
    """Reference D_pcl: exact distances of ``chunk`` GT points to every prediction at a time.

    One pass gives both directions: the row minima (GT -> prediction) and a running column
    minimum (prediction -> GT). Memory is ``chunk x M x 3`` doubles.
    """
    C, C_hat = np.asarray(C, np.float64), np.asarray(C_hat, np.float64)
    d1 = np.empty(len(C))
    d2 = np.full(len(C_hat), np.inf)
    for i in range(0, len(C), chunk):
        d = np.sqrt(((C[i:i + chunk, None, :] - C_hat[None]) ** 2).sum(-1))  # (chunk, M)
        d1[i:i + chunk] = d.min(1)
        np.minimum(d2, d.min(0), out=d2)
    return float((d1.mean() + d2.mean()) / np.linalg.norm(C.max(0) - C.min(0)))


def make_clouds(n_gt: int, n_pred: int, seed: int = 0):
    """A GT cloud on an ellipsoid (0.5-2 m axes) and a noisy prediction (1 cm noise, 2% outliers)."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n_gt, 3))
    C = u / np.linalg.norm(u, axis=1, keepdims=True) * [2.0, 0.8, 0.5]
    C_hat = C[rng.choice(n_gt, n_pred, replace=False)] + rng.normal(scale=0.01, size=(n_pred, 3))
    out = rng.random(n_pred) < 0.02
    C_hat[out] = rng.uniform(-2, 2, size=(out.sum(), 3))
    return C, C_hat


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="benchmarks/results/metrics.csv")
    ap.add_argument("--n-gt", type=int, default=30000)
    ap.add_argument("--n-pred", type=int, default=10000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--chunk", type=int, default=256, help="GT points per brute-force block")
    args = ap.parse_args(argv)
    C, C_hat = make_clouds(args.n_gt, args.n_pred)
    t_bf, v_bf = median_time(lambda: brute_force_d_pcl(C, C_hat, args.chunk), args.repeats)
    t_kd, v_kd = median_time(lambda: d_pcl(C, C_hat), args.repeats)
    common = {"n_gt": args.n_gt, "n_pred": args.n_pred, "repeats": args.repeats, "cpu_count": os.cpu_count(),
              "machine": platform.machine(), "numpy": np.__version__}
    rows = [
        {**common, "method": "brute_force_numpy", "seconds": round(t_bf, 4), "ratio_vs_brute_force": 1.0,
         "d_pcl": v_bf, "max_abs_diff": 0.0, "load_1min": load_1min()},
        {**common, "method": "kdtree_vpdr.metrics.d_pcl", "seconds": round(t_kd, 4),
         "ratio_vs_brute_force": round(t_kd / t_bf, 5), "d_pcl": v_kd, "max_abs_diff": abs(v_kd - v_bf),
         "load_1min": load_1min()},
    ]
    write_csv(args.out, rows, ["n_gt", "n_pred", "method", "seconds", "ratio_vs_brute_force", "d_pcl", "max_abs_diff",
                               "repeats", "load_1min", "cpu_count", "machine", "numpy"])


if __name__ == "__main__":
    main()
