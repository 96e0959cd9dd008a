"""How RGBD tracking starts: the first step with and without ``RGBDConfig.first_step_retry``.

Runs the reconstruct and assess stages (:func:`vpdr.reconstruct.pipeline.reconstruct_rgbd`,
:func:`~vpdr.reconstruct.pipeline.assess_store`, default quality gate) on every synthetic RGBD
sequence of a DAG run folder (``resources/synth/<category>/sequences/*`` with their
``ground_truth/*`` and the extracted ``results/frames/<category>/*``) twice, with the option off and
on, and writes one row per sequence and setting: the first kept step's rotation (deg) and
translation (metres) error against the truth, the worst later step, the median rotation error,
registered fraction, the gate's frame agreement (min over consecutive frames), its verdict and
reason, and the seconds spent tracking.

``--pairs OUT`` also registers every consecutive pair of every sequence (hybrid odometry, no
fitness limit) from three starts: the true relative pose, rest (the identity) and twice the true
step, and writes one row per registration to OUT: its raw fitness (a fraction of all pixels), the
fitness over the source frame's pixels with depth in range (what ``RGBDConfig.min_fitness`` is
compared with), the inlier RMSE and the rotation / translation error, so that the acceptance test
can be read against right (< 0.3 deg) and wrong (> 1 deg) registrations.

Usage::

    python benchmarks/bench_rgbd_start.py --workdir RUN --category chair --out benchmarks/results/rgbd_start.csv \
        [--pairs benchmarks/results/rgbd_fitness.csv]
"""

from __future__ import annotations

import argparse
import csv
import logging
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _bench import cpu_name  # noqa: E402  (benchmarks/ is on sys.path when run as a script)

COLUMNS = ["category", "sequence", "first_step_retry", "n_frames", "n_kept", "first_step_deg", "first_step_err_deg",
           "first_step_err_m", "later_step_err_max_deg", "rot_err_med_deg", "registered_fraction",
           "min_frame_agreement", "weakest_frames", "status", "reason", "seconds", "cpu"]


def _step_errors(R, T, Rg, Tg):
    """(N - 1,) rotation (deg) and translation (metres) errors of each consecutive relative pose."""
    from vpdr.geometry import relative_pose
    from vpdr.metrics.pose import relative_pose_errors

    n = len(R)
    pairs = np.stack([np.arange(n - 1), np.arange(1, n)], 1)
    rot, _ = relative_pose_errors(Rg, Tg, R, T, pairs=pairs)
    _, Tp = relative_pose(R[:-1], T[:-1], R[1:], T[1:])
    _, Tt = relative_pose(Rg[:-1], Tg[:-1], Rg[1:], Tg[1:])
    return rot, np.linalg.norm(Tp - Tt, axis=1)


def bench_sequence(seq_dir: Path, frames_dir: Path, gt_dir: Path, category: str, retry: bool, tmp: Path) -> dict:
    """The reconstruct and assess stages of one sequence (as the DAG runs them) with the option set."""
    from vpdr.geometry import geodesic_angle
    from vpdr.io import open_store
    from vpdr.reconstruct.pipeline import assess_store, reconstruct_rgbd
    from vpdr.reconstruct.quality import QualityConfig
    from vpdr.reconstruct.rgbd import RGBDConfig

    store, out_json = tmp / f"{seq_dir.name}_{retry}.zarr", tmp / f"{seq_dir.name}_{retry}.json"
    q = reconstruct_rgbd(seq_dir, frames_dir, store, category, seq_dir.name, RGBDConfig(first_step_retry=retry))
    row = assess_store(store, out_json, QualityConfig(), category, seq_dir.name, ground_truth=gt_dir)
    s = open_store(store)
    poses = s.poses()
    f = poses["frame_ids"]
    cams = np.load(gt_dir / "cameras.npz")
    rot, tra = _step_errors(poses["R"], poses["T"], cams["R"][f], cams["T"][f])
    return {
        "category": category, "sequence": seq_dir.name, "first_step_retry": retry,
        "n_frames": q.get("n_input_frames"), "n_kept": len(f),
        "first_step_deg": float(np.degrees(geodesic_angle(cams["R"][f[1]] @ cams["R"][f[0]].T))),
        "first_step_err_deg": rot[0], "first_step_err_m": tra[0],
        "later_step_err_max_deg": float(rot[1:].max()) if len(rot) > 1 else float("nan"),
        "rot_err_med_deg": row.get("rot_err_med_deg"), "registered_fraction": row.get("registered_fraction"),
        "min_frame_agreement": row.get("min_frame_agreement"), "weakest_frames": row.get("weakest_frames"),
        "status": row["status"], "reason": row["reason"],
        "seconds": q.get("timings", {}).get("total"), "cpu": cpu_name(),
    }


PAIR_COLUMNS = ["category", "sequence", "frame", "start", "fitness", "fitness_usable", "usable_fraction",
                "inlier_rmse", "rot_err_deg", "trans_err_m"]


def pair_fitness(seq_dir: Path, gt_dir: Path, category: str) -> list[dict]:
    """Every consecutive pair registered from the true pose, rest and twice the step (no fitness limit)."""
    import open3d.core as o3c

    from vpdr.geometry import geodesic_angle, invert_pose
    from vpdr.io import sequence as seqio
    from vpdr.reconstruct import rgbd

    cfg = rgbd.RGBDConfig(min_fitness=0.0)
    colors = np.stack([seqio.read_rgb(p) for p in seqio.list_frames(seq_dir / seqio.RGB_DIR)])
    depths = np.stack([seqio.read_depth_png(p) for p in seqio.list_frames(seq_dir / seqio.DEPTH_DIR)])
    K = seqio.read_intrinsics(seq_dir / seqio.INTRINSICS)["K"]
    cams = seqio.read_cameras(gt_dir / seqio.CAMERAS)
    c, d, Ks = rgbd._resize(colors, depths, K, cfg.working_scale)  # the tracker's own working size
    odo = rgbd._HybridOdometry(c, d, Ks, cfg, o3c.Device(rgbd.DEVICE))
    Rw, Cw = invert_pose(cams["R"], cams["T"])  # camera-to-world
    P = np.tile(np.eye(4), (len(d), 1, 1))
    P[:, :3, :3], P[:, :3, 3] = Rw, Cw
    rows = []
    for i in range(1, len(d)):
        true = np.linalg.inv(P[i - 1]) @ P[i]  # frame i in frame i-1's camera
        usable = odo.usable_fraction(i)
        for start, init in (("true", true), ("rest", np.eye(4)), ("twice_the_step", true @ true)):
            T, fit, rmse = odo.register(i, i - 1, init)
            rows.append({"category": category, "sequence": seq_dir.name, "frame": i, "start": start,
                         "fitness": fit, "fitness_usable": fit / max(usable, 1e-9), "usable_fraction": usable,
                         "inlier_rmse": rmse,
                         "rot_err_deg": float(np.degrees(geodesic_angle(T[:3, :3] @ true[:3, :3].T))),
                         "trans_err_m": float(np.linalg.norm(T[:3, 3] - true[:3, 3]))})
    return rows


def _summarize_pairs(rows: list[dict], min_fitness: float) -> None:
    a = {k: np.array([r[k] for r in rows], float) for k in ("fitness", "fitness_usable", "inlier_rmse", "rot_err_deg")}
    right, wrong = a["rot_err_deg"] < 0.3, a["rot_err_deg"] > 1.0
    print(f"{len(rows)} registrations: {right.sum()} right (< 0.3 deg), {wrong.sum()} wrong (> 1 deg)")
    for k in ("fitness", "fitness_usable", "inlier_rmse"):
        print(f"  {k}: right min {a[k][right].min():.3f} median {np.median(a[k][right]):.3f}; "
              f"wrong median {np.median(a[k][wrong]):.3f} max {a[k][wrong].max():.3f}")
    for k in ("fitness", "fitness_usable"):
        print(f"  {k} < {min_fitness}: {(a[k][right] < min_fitness).sum()} right rejected, "
              f"{(a[k][wrong] >= min_fitness).sum()} wrong accepted")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--workdir", type=Path, required=True, help="a DAG run folder with resources/synth/<category>")
    ap.add_argument("--category", default="chair")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "rgbd_start.csv")
    ap.add_argument("--pairs", type=Path, default=None, help="also write every pair's registrations here")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    root = args.workdir / "resources" / "synth" / args.category
    seqs = sorted(p for p in (root / "sequences").iterdir() if (p / "depth").is_dir())
    if not seqs:
        sys.exit(f"{root / 'sequences'}: no RGBD sequences (render them with the DAG first)")
    frames = args.workdir / "results" / "frames" / args.category
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seq in seqs:
            if not (frames / seq.name).is_dir():  # e.g. a held-out sequence the DAG never reconstructs
                print(f"{seq.name}: skipped, no extracted frames in {frames / seq.name}", flush=True)
                continue
            for retry in (False, True):
                rows.append(bench_sequence(seq, frames / seq.name, root / "ground_truth" / seq.name, args.category,
                                           retry, Path(tmp)))
                r = rows[-1]
                print(f"{seq.name} retry={retry}: first step {r['first_step_err_deg']:.2f} deg, later max "
                      f"{r['later_step_err_max_deg']:.2f}, median {r['rot_err_med_deg']:.2f}, agreement "
                      f"{r['min_frame_agreement']:.2f}: {r['status']} {r['reason']}", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
    for retry in (False, True):
        sel = [r for r in rows if r["first_step_retry"] == retry]
        bad = sum(r["first_step_err_deg"] > 1.0 for r in sel)
        exc = sum(r["status"] != "ok" for r in sel)
        print(f"first_step_retry={retry}: first step > 1 deg off on {bad}/{len(sel)}, gate excludes {exc}")
    print(f"wrote {os.path.relpath(args.out)}")
    if args.pairs is not None:
        from vpdr.reconstruct.rgbd import RGBDConfig

        pairs = [r for seq in seqs if (frames / seq.name).is_dir()
                 for r in pair_fitness(seq, root / "ground_truth" / seq.name, args.category)]
        args.pairs.parent.mkdir(parents=True, exist_ok=True)
        with open(args.pairs, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=PAIR_COLUMNS)
            w.writeheader()
            w.writerows(pairs)
        _summarize_pairs(pairs, RGBDConfig().min_fitness)
        print(f"wrote {os.path.relpath(args.pairs)}")


if __name__ == "__main__":
    main()
