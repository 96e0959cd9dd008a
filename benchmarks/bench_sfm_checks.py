"""The ground-truth-free SfM checks against ground truth: which models they keep and which they fail.

Run from the repository root (prefix with ``nice`` on a shared machine)::

    python benchmarks/bench_sfm_checks.py [--out benchmarks/results/sfm_checks.csv] [--seeds 10]
        [--split-at-breaks] [--trim-end-frames 2] [--threads 2] [--default-seeds 4]

Synthetic cars through frame extraction and COLMAP with *estimated* intrinsics (the setting in
which the global mapper returns wrong models without failing, FACTS.md), in two settings:
``harsh`` (weak texture, 12-14 frames 25-30 degrees apart, 120x160) and ``default`` (the
generator's defaults, 40-48 frames). Per model (after the cut at breaks, ``breaks`` of them, and
the optional trim of breaks at an end of the path, ``trimmed`` frames): the median and max
rotation error of the registered frames after Sim(3) (ground truth),
and what each check sees: ``link_ratio`` (the default jump check), ``step_ratio`` (the
old one, off by default), ``points_per_image``, and the default verdict.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
from _bench import cpu_name, write_csv

from vpdr import synth
from vpdr.frames import FramesConfig, extract_frames
from vpdr.geometry import align_poses_sim3, geodesic_angle
from vpdr.io import sequence as seqio
from vpdr.reconstruct.sfm import SfMConfig, run_sfm

SETTINGS = {
    "harsh": dict(n_frames=(12, 14), max_step_deg=0, height=120, width=160, texture_scales=(2.0, 6.0, 12.0),
                  gt_points=2000),
    "default": dict(n_frames=(40, 48), max_step_deg=0, gt_points=2000),
}


def one(setting: str, seed: int, root: Path, split: bool = False, threads: int = 2, trim: int = 0) -> dict:
    w = root / f"{setting}{seed}"
    synth.generate_sequence("car", seed, w / "seq", w / "gt", synth.SynthConfig(**SETTINGS[setting]), seed=seed)
    extract_frames(w / "seq" / seqio.VIDEO, w / "images", seqio.read_intrinsics(w / "seq" / seqio.INTRINSICS),
                   FramesConfig(max_frames=None, select_sharpest=False))
    res = run_sfm(w / "images", w / "sfm", None, SfMConfig(threads=threads, split_at_breaks=split,
                                                                trim_end_frames=trim))
    cams = seqio.read_cameras(w / "gt" / seqio.CAMERAS)
    m = res.registered
    row = {"setting": setting, "seed": seed, "threads": threads, "cpu": cpu_name(), "n_frames": len(m),
           "registered": int(m.sum()),
           "link_ratio": res.link_ratio, "step_ratio": res.step_ratio, "points_per_image": res.points_per_image,
           "breaks": len(res.breaks), "trimmed": len(res.trimmed), "status": res.status, "reason": res.reason,
           "rot_err_med_deg": float("nan"), "rot_err_max_deg": float("nan")}
    if m.sum() >= 3:
        a = align_poses_sim3(res.R[m], res.T[m], cams["R"][m], cams["T"][m])
        e = np.degrees(geodesic_angle(a["R"], cams["R"][m]))
        row["rot_err_med_deg"], row["rot_err_max_deg"] = float(np.median(e)), float(e.max())
    return row


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="benchmarks/results/sfm_checks.csv")
    ap.add_argument("--seeds", type=int, default=10, help="harsh seeds 0..N-1 (default setting: 4 seeds)")
    ap.add_argument("--threads", type=int, default=2, help="SfMConfig.threads (COLMAP's thread count)")
    ap.add_argument("--default-seeds", type=int, default=4, help="default-texture seeds 0..N-1")
    ap.add_argument("--split-at-breaks", action="store_true", help="SfMConfig.split_at_breaks (off by default)")
    ap.add_argument("--trim-end-frames", type=int, default=0, help="SfMConfig.trim_end_frames (0 = off, the default)")
    a = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory(prefix="vpdr_sfm_checks_") as tmp:
        for seed in range(a.seeds):
            rows.append(one("harsh", seed, Path(tmp), a.split_at_breaks, a.threads, a.trim_end_frames))
            print(rows[-1], flush=True)
        for seed in range(a.default_seeds):
            rows.append(one("default", seed, Path(tmp), a.split_at_breaks, a.threads, a.trim_end_frames))
            print(rows[-1], flush=True)
    write_csv(a.out, rows)


if __name__ == "__main__":
    main()
