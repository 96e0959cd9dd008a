"""Benchmark of the RGB reconstruction branch: seconds per frame of each stage, and sequential vs
exhaustive matching on a 100-frame walk-around video (time and registered fraction).

Writes ``benchmarks/results/sfm.csv`` with one row per (stage, matching):

    stage            extraction (frames from video), sift, matching, mapping, dense, sfm_total
    matching         sequential | exhaustive | "" (stages that do not depend on it)
    n_frames         frames in the sequence
    seconds          wall-clock seconds of the stage
    seconds_per_frame
    n_pairs          image pairs matched (matching rows)
    registered_fraction, rot_err_med_deg, centre_err_med_rel   (sfm_total rows; errors after Sim(3)
                     against the generator's ground truth, centre error in path radii)
    peak_rss_mb      peak resident memory of the process doing the stage (COLMAP: its child process)
    threads

and a final row ``stage=ratio``: exhaustive / sequential matching time (``seconds``) and registered
fraction difference. Usage::

    nice python benchmarks/bench_sfm.py [--frames 100] [--threads 2] [--out benchmarks/results/sfm.csv]

The sequence is the synthetic car (vpdr.synth) on a full circle, read back from its mp4v video.
"""

from __future__ import annotations

import argparse
import csv
import json
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

from vpdr.frames import FramesConfig, extract_frames
from vpdr.geometry import align_poses_sim3, camera_centre, geodesic_angle
from vpdr.io import sequence as seqio
from vpdr.reconstruct.dense import DenseConfig, dense_depth
from vpdr.reconstruct.sfm import SfMConfig, run_sfm
from vpdr.synth import SynthConfig, generate_sequence

FIELDS = ["stage", "matching", "n_frames", "seconds", "seconds_per_frame", "n_pairs", "registered_fraction",
          "rot_err_med_deg", "centre_err_med_rel", "peak_rss_mb", "threads"]


def _rss_mb(who) -> float:
    return resource.getrusage(who).ru_maxrss / 1024.0  # Linux: KiB


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "sfm.csv")
    ap.add_argument("--work", type=Path, default=None, help="scratch folder (default: a temporary one)")
    args = ap.parse_args(argv)

    tmp = tempfile.TemporaryDirectory() if args.work is None else None
    work = Path(tmp.name) if tmp else args.work
    n = args.frames
    rows = []
    seq, gt = work / "seq", work / "gt"
    synth_cfg = SynthConfig(n_frames=(n, n), arc_deg=(360.0, 360.0), max_step_deg=360.0 / max(n - 1, 1) + 1.0)
    generate_sequence("car", 0, seq, gt, synth_cfg, seed=args.seed)
    cams = seqio.read_cameras(gt / seqio.CAMERAS)
    radius = json.loads((gt / seqio.META).read_text())["path_radius"]

    t = time.perf_counter()
    intr = seqio.read_intrinsics(seq / seqio.INTRINSICS)
    df = extract_frames(seq / seqio.VIDEO, work / "frames" / "images", intr, FramesConfig(max_frames=None),
                        index_path=work / "frames" / "frames.parquet")
    dt = time.perf_counter() - t
    n = int(df.selected.sum())
    sf = df[df.selected].source_frame.to_numpy()
    K = np.array(df.attrs["K"])
    base = {"n_frames": n, "threads": args.threads}
    rows.append({**base, "stage": "extraction", "matching": "", "seconds": dt, "seconds_per_frame": dt / n,
                 "peak_rss_mb": _rss_mb(resource.RUSAGE_SELF)})

    results = {}
    for matching in ("sequential", "exhaustive"):
        res = run_sfm(work / "frames" / "images", work / f"sfm_{matching}", K,
                      SfMConfig(matching=matching, threads=args.threads), source_frames=sf)
        results[matching] = res
        rss = _rss_mb(resource.RUSAGE_CHILDREN)
        m = res.registered
        rot = centre = float("nan")
        if m.sum() >= 3:
            Rg, Tg = cams["R"][sf], cams["T"][sf]
            a = align_poses_sim3(res.R[m], res.T[m], Rg[m], Tg[m])
            rot = float(np.median(np.degrees(geodesic_angle(a["R"], Rg[m]))))
            dc = camera_centre(a["R"], a["T"]) - camera_centre(Rg[m], Tg[m])
            centre = float(np.median(np.linalg.norm(dc, axis=1))) / radius
        for stage, key in (("sift", "extraction"), ("matching", "matching"), ("mapping", "mapping")):
            s = res.timings.get(key, float("nan"))
            rows.append({**base, "stage": stage, "matching": matching, "seconds": s,
                         "seconds_per_frame": s / n, "n_pairs": res.n_pairs if stage == "matching" else "",
                         "peak_rss_mb": rss})
        s = res.timings["total"]
        rows.append({**base, "stage": "sfm_total", "matching": matching, "seconds": s,
                     "seconds_per_frame": s / n, "n_pairs": res.n_pairs,
                     "registered_fraction": res.registered_fraction, "rot_err_med_deg": rot,
                     "centre_err_med_rel": centre, "peak_rss_mb": rss})

    res = results["sequential"]
    images = np.stack([seqio.read_rgb(p) for p in seqio.list_frames(work / "frames" / "images")])
    t = time.perf_counter()
    dense_depth(images, res.K, res.R, res.T, res.points3D, DenseConfig(threads=args.threads), res.registered)
    dt = time.perf_counter() - t
    rows.append({**base, "stage": "dense", "matching": "", "seconds": dt, "seconds_per_frame": dt / n,
                 "peak_rss_mb": _rss_mb(resource.RUSAGE_SELF)})

    seq_r, exh_r = results["sequential"], results["exhaustive"]
    rows.append({**base, "stage": "ratio", "matching": "exhaustive/sequential",
                 "seconds": exh_r.timings["matching"] / seq_r.timings["matching"],
                 "n_pairs": exh_r.n_pairs / max(seq_r.n_pairs, 1),
                 "registered_fraction": exh_r.registered_fraction - seq_r.registered_fraction})

    args.out.parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.4g}" if isinstance(v, float) else v) for k, v in r.items()})
    if tmp:
        tmp.cleanup()


if __name__ == "__main__":
    main()
