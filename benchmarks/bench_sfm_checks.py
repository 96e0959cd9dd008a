"""The ground-truth-free SfM checks against ground truth: which models they keep and which they fail.

Run from the repository root (prefix with ``nice`` on a shared machine)::

    python benchmarks/bench_sfm_checks.py [--out benchmarks/results/sfm_checks.csv] [--seeds 10]
        [--split-at-breaks] [--trim-end-frames 2] [--threads 2] [--default-seeds 4] [--no-ladder]
        [--hard-captures benchmarks/recorded/hard_captures.csv]

Synthetic cars through frame extraction and COLMAP with *estimated* intrinsics (the setting in
which the global mapper returns wrong models without failing, FACTS.md), in two settings:
``harsh`` (weak texture, 12-14 frames 25-30 degrees apart, 120x160) and ``default`` (the
generator's defaults, 40-48 frames). Per model (after the cut at breaks, ``breaks`` of them, and
the optional trim of breaks at an end of the path, ``trimmed`` frames): the median and max
rotation error of the registered frames after Sim(3) (ground truth), the fallback ladder's
``attempts`` and the ``recipe`` of the kept model (the shipped ladder unless ``--no-ladder``),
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
    # camera on a tripod, the object turning 10 degrees per frame (SfMConfig.object_masks detects it)
    "turntable": dict(capture="turntable", n_frames=(36, 36), max_step_deg=0, gt_points=2000),
}


def one(setting: str, seed: int, root: Path, split: bool = False, threads: int = 2, trim: int = 0,
        ladder: bool = True, category: str = "car", max_aim_deg: float = SfMConfig.max_aim_deg) -> dict:
    w = root / f"{setting}{category}{seed}"
    synth.generate_sequence(category, seed, w / "seq", w / "gt", synth.SynthConfig(**SETTINGS[setting]), seed=seed)
    extract_frames(w / "seq" / seqio.VIDEO, w / "images", seqio.read_intrinsics(w / "seq" / seqio.INTRINSICS),
                   FramesConfig(max_frames=None, select_sharpest=False))
    cfg = SfMConfig(threads=threads, split_at_breaks=split, trim_end_frames=trim, max_aim_deg=max_aim_deg)
    if not ladder:
        cfg.ladder = []
    res = run_sfm(w / "images", w / "sfm", None, cfg)
    cams = seqio.read_cameras(w / "gt" / seqio.CAMERAS)
    m = res.registered
    row = {"setting": setting, "category": category, "seed": seed, "threads": threads, "cpu": cpu_name(),
           "n_frames": len(m),
           "registered": int(m.sum()),
           "link_ratio": res.link_ratio, "step_ratio": res.step_ratio, "points_per_image": res.points_per_image,
           "breaks": len(res.breaks), "trimmed": len(res.trimmed), "status": res.status, "reason": res.reason,
           "attempts": len(res.attempts), "masks": res.masks, "aim_deg": res.aim_deg,
           "recipe": res.recipe,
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
    ap.add_argument("--first-seed", type=int, default=0, help="harsh seeds first..first+N-1 (fresh seeds: 16)")
    ap.add_argument("--threads", type=int, default=2, help="SfMConfig.threads (COLMAP's thread count)")
    ap.add_argument("--default-seeds", type=int, default=4, help="default-texture seeds 0..N-1")
    ap.add_argument("--split-at-breaks", action="store_true", help="SfMConfig.split_at_breaks (off by default)")
    ap.add_argument("--trim-end-frames", type=int, default=0, help="SfMConfig.trim_end_frames (0 = off, the default)")
    ap.add_argument("--turntable-seeds", type=int, default=0, help="turntable car and chair seeds 0..N-1")
    ap.add_argument("--max-aim-deg", type=float, default=SfMConfig.max_aim_deg,
                    help="SfMConfig.max_aim_deg (inf = off)")
    ap.add_argument("--no-ladder", action="store_true", help="SfMConfig.ladder = [] (one COLMAP run per sequence)")
    ap.add_argument("--hard-captures", default=None,
                    help="also write the hard-captures table (case, frames, registered, rot_err_med_deg, status, "
                         "attempts) here")
    a = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory(prefix="vpdr_sfm_checks_") as tmp:
        for seed in range(a.first_seed, a.first_seed + a.seeds):
            rows.append(one("harsh", seed, Path(tmp), a.split_at_breaks, a.threads, a.trim_end_frames,
                            not a.no_ladder, max_aim_deg=a.max_aim_deg))
            print(rows[-1], flush=True)
        for seed in range(a.default_seeds):
            rows.append(one("default", seed, Path(tmp), a.split_at_breaks, a.threads, a.trim_end_frames,
                            not a.no_ladder, max_aim_deg=a.max_aim_deg))
            print(rows[-1], flush=True)
        for seed in range(a.turntable_seeds):
            for category in ("car", "chair"):
                rows.append(one("turntable", seed, Path(tmp), a.split_at_breaks, a.threads, a.trim_end_frames,
                                not a.no_ladder, category, a.max_aim_deg))
                print(rows[-1], flush=True)
    write_csv(a.out, rows)
    if a.hard_captures:
        write_csv(a.hard_captures, [hard_capture_row(r) for r in rows])


def hard_capture_row(r: dict) -> dict:
    """One row of benchmarks/recorded/hard_captures.csv (the issue's columns) from a bench row."""
    case = {"harsh": "weak_texture", "default": "good_car", "turntable": f"turntable_{r['category']}"}[r["setting"]]
    case = f"{case}_{r['seed']}"
    return {"case": case, "frames": r["n_frames"], "registered": r["registered"],
            "rot_err_med_deg": r["rot_err_med_deg"], "status": r["status"], "attempts": r["attempts"],
            "recipe": r["recipe"], "cpu": r["cpu"]}


if __name__ == "__main__":
    main()
