"""How RGBD tracking starts: the first step with and without ``RGBDConfig.first_step_retry``.

Runs the reconstruct and assess stages (:func:`vpdr.reconstruct.pipeline.reconstruct_rgbd`,
:func:`~vpdr.reconstruct.pipeline.assess_store`, default quality gate) on every synthetic RGBD
sequence of a DAG run folder (``resources/synth/<category>/sequences/*`` with their
``ground_truth/*`` and the extracted ``results/frames/<category>/*``) twice, with the option off and
on, and writes one row per sequence and setting: the first kept step's rotation (deg) and
translation (metres) error against the truth, the worst later step, the median rotation error,
registered fraction, the gate's frame agreement (min over consecutive frames), its verdict and
reason, and the seconds spent tracking.

Usage::

    python benchmarks/bench_rgbd_start.py --workdir RUN --category chair --out benchmarks/results/rgbd_start.csv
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


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--workdir", type=Path, required=True, help="a DAG run folder with resources/synth/<category>")
    ap.add_argument("--category", default="chair")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "rgbd_start.csv")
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


if __name__ == "__main__":
    main()
