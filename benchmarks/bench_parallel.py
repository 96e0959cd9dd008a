"""Benchmark of the in-stage parallelism (vpdr.parallel, issue 8): 1 vs 2 workers, in one run.

Run from the repository root::

    python benchmarks/bench_parallel.py [--out benchmarks/results/parallel.csv] [--repeats 3]

Stages, on one synthetic car sequence (vpdr.synth, the toy config's resolution) with its exact
cameras:

- ``dense_depth``: per-frame CPU multi-view depth (:func:`vpdr.reconstruct.dense.dense_depth`);
- ``fuse``: the ground-truth cloud fusion (:func:`vpdr.reconstruct.fuse.fuse_pointcloud`: per-frame
  back-projection in parallel, then merging, sampling and filtering, which stay serial);
- ``cloud_metrics``: mVIoU and mD_pcl over test images (:func:`vpdr.evaluate.run.cloud_metrics`,
  3·10^4-point GT clouds vs 10^4-point predictions).

Each row: stage, workers, median seconds over the repeats, speed-up vs 1 worker, and whether the
output equals the 1-worker output bitwise. The 1-minute load average is recorded: on a shared
2-core machine the ratio is only meaningful when nothing else runs.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import tempfile
from pathlib import Path

import numpy as np
from _bench import median_time, write_csv  # benchmarks/ is on sys.path when run as a script

from vpdr.evaluate.run import EvalConfig, cloud_metrics
from vpdr.geometry import depth_to_points, invert_pose
from vpdr.io import sequence as seqio
from vpdr.reconstruct.dense import DenseConfig, dense_depth
from vpdr.reconstruct.fuse import FuseConfig, fuse_pointcloud
from vpdr.synth import SynthConfig, generate_sequence


def _sequence(root: Path, n_frames: int):
    cfg = SynthConfig(height=120, width=160, n_frames=(n_frames, n_frames))
    generate_sequence("car", 0, root / "seq", root / "gt", cfg, seed=0)
    cams = np.load(root / "gt" / seqio.CAMERAS)
    gt = np.load(root / "gt" / seqio.FRAMES)
    images = np.stack([seqio.read_rgb(p) for p in sorted((root / "seq" / seqio.RGB_DIR).glob("*.png"))])
    return images, cams["K"], cams["R"], cams["T"], gt["depth"]


def _sparse_points(K, R, T, depth, every=6, rng=None):
    """A stand-in for SfM's sparse points: every ``every``-th GT depth pixel of a few frames, world frame."""
    Rc, Tc = invert_pose(R, T)
    pts = []
    for i in range(0, len(depth), max(1, len(depth) // 6)):
        X = depth_to_points(depth[i], K[i])[::every, ::every][depth[i][::every, ::every] > 0]
        pts.append(X @ Rc[i].T + Tc[i])
    return np.concatenate(pts)


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return a == b
    if isinstance(a, tuple):
        return all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    return np.array_equal(a, b)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="benchmarks/results/parallel.csv")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--images", type=int, default=24, help="test images of the cloud-metrics stage")
    args = ap.parse_args(argv)

    with tempfile.TemporaryDirectory() as tmp:
        images, K, R, T, depth = _sequence(Path(tmp), args.frames)
    points3D = _sparse_points(K, R, T, depth)
    rng = np.random.default_rng(0)
    gt_clouds = [rng.standard_normal((30_000, 3)) * [1.0, 0.5, 0.3] for _ in range(args.images)]
    pred_clouds = [g[:10_000] + 0.02 * rng.standard_normal((10_000, 3)) for g in gt_clouds]

    stages = {
        "dense_depth": lambda w: dense_depth(images, K[0], R, T, points3D, DenseConfig(threads=w, method="sgbm")),
        "fuse": lambda w: fuse_pointcloud(depth, None, K, R, T, FuseConfig(threads=w))[0],
        "cloud_metrics": lambda w: cloud_metrics(gt_clouds, pred_clouds, False,
                                                 dataclasses.replace(EvalConfig(), threads=w),
                                                 np.random.default_rng(1)),
    }
    rows = []
    for name, run in stages.items():
        t1, ref = median_time(lambda run=run: run(1), args.repeats)
        for w in (1, 2):
            t, out = (t1, ref) if w == 1 else median_time(lambda run=run, w=w: run(w), args.repeats)
            rows.append({"stage": name, "workers": w, "seconds": round(t, 3), "speedup_vs_1": round(t1 / t, 2),
                         "same_output": _same(out, ref), "frames": args.frames, "images": args.images,
                         "load_1min": round(os.getloadavg()[0], 2), "cpus": os.cpu_count(),
                         "machine": platform.machine()})
            print(rows[-1], flush=True)
    print(f"wrote {write_csv(args.out, rows)}")


if __name__ == "__main__":
    main()
