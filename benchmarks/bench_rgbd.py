"""RGBD tracking, TSDF integration and GT-cloud fusion: speed, accuracy and peak memory.

Writes ``benchmarks/results/rgbd.csv`` (one row per sequence x variant x stage). Sequences: real
7-Scenes RedKitchen frames 0-149 (when ``../shared/data`` is present) and synthetic chairs from
``vpdr.synth.generate_sequence`` (default SynthConfig, seed 0). Every run happens in a fresh
process so that ``peak_rss_mb`` (``resource.getrusage``; Open3D allocates outside Python, so
``tracemalloc`` would miss it) is that run's own peak.

Columns: ``sequence, stage, variant, method, working_scale, n_frames, seconds_total,
seconds_per_frame, rot_med_deg, centre_med_m, centre_med_rel, rot_med_deg_centres_only,
centre_med_rel_centres_only, tracked_fraction, status, n_keyframes, n_loops, cloud_acc_med_rel,
cloud_comp_med_rel, peak_rss_mb, load_avg`` (``*_rel``: chairs relative to the path radius,
clouds relative to the object size; ``load_avg``: the machine's 1-minute load when the run
started, since it is shared and timings scale with it).

``--frame-counts 4 8 16`` adds ``stage = tracking_time`` rows instead: the first n frames of a
synthetic chair filmed with 20-degree steps at 60x80 (the frames whose tracking once ran for
minutes per frame: Open3D's ray cast read past its range map) and at 240x320, one row per n and
method, so that the time per frame can be read against n.

Usage::

    python benchmarks/bench_rgbd.py [--chairs 2] [--quick] [--out benchmarks/results/rgbd.csv]
    python benchmarks/bench_rgbd.py --frame-counts 4 8 16 --out benchmarks/results/rgbd_time.csv
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import csv
import logging
import multiprocessing as mp
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SEVEN_SCENES = ROOT.parent / "shared" / "data" / "7scenes_redkitchen_000-149"

# name -> RGBDConfig overrides
VARIANTS = {
    "hybrid": {"method": "hybrid"},
    "hybrid_no_loops": {"method": "hybrid", "loop_closure": False},
    "hybrid_frame_to_frame": {"method": "hybrid", "keyframe_angle_deg": 0.0, "loop_closure": False},
    "hybrid_scale_0.25": {"method": "hybrid", "working_scale": 0.25},
    "hybrid_scale_1.0": {"method": "hybrid", "working_scale": 1.0},
    "frame_to_model": {"method": "frame_to_model", "fallback": False},
    "frame_to_model_fallback": {"method": "frame_to_model"},
    "frame_to_model_tuned": {"method": "frame_to_model", "fallback": False, "f2m_odometry_init": True,
                             "f2m_double_raycast": True, "trunc_voxel_multiplier": 8.0},
    "frame_to_model_scale_1.0": {"method": "frame_to_model", "fallback": False, "working_scale": 1.0},
}
QUICK = ("hybrid", "frame_to_model", "frame_to_model_fallback")

COLUMNS = ["sequence", "stage", "variant", "method", "working_scale", "n_frames", "seconds_total",
           "seconds_per_frame", "rot_med_deg", "centre_med_m", "centre_med_rel", "rot_med_deg_centres_only",
           "centre_med_rel_centres_only", "tracked_fraction", "status", "n_keyframes", "n_loops",
           "cloud_acc_med_rel", "cloud_comp_med_rel", "peak_rss_mb", "load_avg"]


def load_sequence(spec: dict):
    """(colors, depths, K, R_gt, T_gt, extra) of a 7-Scenes or synthetic sequence."""
    from vpdr.geometry import invert_pose
    from vpdr.io import sequence as seqio

    if spec["kind"] == "7scenes":
        d = Path(spec["path"])
        ids = range(150)
        colors = np.stack([seqio.read_rgb(d / f"frame-{i:06d}.color.jpg") for i in ids])
        depths = np.stack([seqio.read_depth_png(d / f"frame-{i:06d}.depth.png") for i in ids])
        depths[depths >= 65.0] = 0.0
        c2w = np.stack([np.loadtxt(d / f"frame-{i:06d}.pose.txt") for i in ids])
        R, T = invert_pose(c2w[:, :3, :3], c2w[:, :3, 3])
        K = np.loadtxt(d / "camera-intrinsics.txt")
        view = float(np.median(depths[depths > 0]))
        return colors, depths, K, R, T, {"axis_length": view, "radius": None, "gt": None}
    seq, gt = Path(spec["path"]) / "seq", Path(spec["path"]) / "gt"
    n = spec.get("first")  # the first n frames only (tracking_time rows)
    colors = np.stack([seqio.read_rgb(p) for p in seqio.list_frames(seq / seqio.RGB_DIR)[:n]])
    depths = np.stack([seqio.read_depth_png(p) for p in seqio.list_frames(seq / seqio.DEPTH_DIR)[:n]])
    K = seqio.read_intrinsics(seq / seqio.INTRINSICS)["K"]
    cams = seqio.read_cameras(gt / seqio.CAMERAS)
    return (colors, depths, K, cams["R"][:n], cams["T"][:n],
            {"axis_length": None, "radius": spec["radius"], "gt": gt})


def _row(spec, **kw):
    row = dict.fromkeys(COLUMNS, "")
    row.update(sequence=spec["name"], load_avg=round(os.getloadavg()[0], 2), **kw)
    return row


def run_tracking(spec: dict, variant: str, stage: str = "tracking") -> list[dict]:
    """Track one sequence with one variant (in a fresh process); returns one CSV row."""
    from vpdr.reconstruct.rgbd import RGBDConfig, pose_errors, track_rgbd

    load = os.getloadavg()[0]
    colors, depths, K, R_gt, T_gt, extra = load_sequence(spec)
    cfg = RGBDConfig(**VARIANTS[variant])
    res = track_rgbd(colors, depths, K, cfg, name=spec["name"])
    row = _row(spec, stage=stage, variant=variant, method=cfg.method, working_scale=cfg.working_scale,
               n_frames=len(depths), seconds_total=round(res.timings["total"], 3),
               seconds_per_frame=round(res.timings["seconds_per_frame"], 4),
               tracked_fraction=round(res.tracked_fraction, 3), status=res.status,
               n_keyframes=len(res.keyframes), n_loops=len(res.loop_closures))
    row["load_avg"] = round(load, 2)
    if res.tracked.sum() >= 3:
        e = pose_errors(res.R, res.T, R_gt, T_gt, mask=res.tracked, axis_length=extra["axis_length"])
        row.update(rot_med_deg=round(e["rot_med_deg"], 3), centre_med_m=round(e["centre_med"], 4),
                   rot_med_deg_centres_only=round(e["rot_med_deg_centres_only"], 3))
        if extra["radius"]:
            row["centre_med_rel"] = round(e["centre_med"] / extra["radius"], 4)
            row["centre_med_rel_centres_only"] = round(e["centre_med_centres_only"] / extra["radius"], 4)
    row["peak_rss_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    return [row]


def run_fusion(spec: dict) -> list[dict]:
    """TSDF integration speed, and GT-cloud fusion accuracy per sampling / smoothing option."""
    import open3d as o3d
    from scipy.spatial import cKDTree

    from vpdr.reconstruct.fuse import FuseConfig, TSDFConfig, fuse_pointcloud, integrate_tsdf
    from vpdr.reconstruct.rgbd import RGBDConfig, pose_errors, track_rgbd

    load = os.getloadavg()[0]
    colors, depths, K, R_gt, T_gt, extra = load_sequence(spec)
    res = track_rgbd(colors, depths, K, RGBDConfig(), name=spec["name"])
    rows = []
    t = time.perf_counter()
    tsdf = integrate_tsdf(depths, K, res.R, res.T, colors=colors, cfg=TSDFConfig(voxel_size=0.01))
    rows.append(_row(spec, stage="tsdf_integration", variant="voxel_0.01", method="tsdf",
                     working_scale=1.0, n_frames=len(depths), seconds_total=round(time.perf_counter() - t, 3),
                     seconds_per_frame=round(tsdf["seconds_per_frame"], 4)))
    if extra["gt"] is None:  # no object to isolate in 7-Scenes
        rows[-1]["peak_rss_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
        rows[-1]["load_avg"] = round(load, 2)
        return rows
    e = pose_errors(res.R, res.T, R_gt, T_gt, mask=res.tracked)
    mesh = o3d.io.read_triangle_mesh(str(extra["gt"] / "mesh.ply"))
    V = np.asarray(mesh.vertices)
    size = float(np.linalg.norm(V.max(0) - V.min(0)))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    gt_pts = np.asarray(o3d.io.read_point_cloud(str(extra["gt"] / "points.ply")).points)
    for variant, kw in {"default": {}, "no_laplacian": {"laplacian_iterations": 0},
                        "laplacian_knn20_it5": {"laplacian_iterations": 5, "laplacian_knn": 20},
                        "fps": {"sampling": "fps"}}.items():
        t = time.perf_counter()
        conf = (depths > 0).astype(np.float32)
        pts, info = fuse_pointcloud(depths, conf, K, res.R, res.T, FuseConfig(**kw))
        dt = time.perf_counter() - t
        P = e["s"] * pts @ e["R_a"].T + e["t"]
        acc = scene.compute_distance(o3d.core.Tensor(P.astype(np.float32))).numpy()
        comp, _ = cKDTree(P).query(gt_pts)
        rows.append(_row(spec, stage="gt_fusion", variant=variant, method="points", n_frames=len(depths),
                         seconds_total=round(dt, 3), seconds_per_frame=round(dt / len(depths), 4),
                         cloud_acc_med_rel=round(float(np.median(acc)) / size, 5),
                         cloud_comp_med_rel=round(float(np.median(comp)) / size, 5)))
    for r in rows:
        r["peak_rss_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
        r["load_avg"] = round(load, 2)
    return rows


def _in_fresh_process(fn, *args):
    ctx = mp.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=1, mp_context=ctx, max_tasks_per_child=1) as ex:
        return ex.submit(fn, *args).result()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "rgbd.csv")
    ap.add_argument("--chairs", type=int, default=2, help="synthetic chair sequences (indices 0..n-1)")
    ap.add_argument("--quick", action="store_true", help=f"only the variants {QUICK}")
    ap.add_argument("--variants", nargs="*", default=None, help=f"subset of {list(VARIANTS)}")
    ap.add_argument("--frame-counts", type=int, nargs="*", default=None,
                    help="tracking_time rows only: track the first n frames of 20-degree-step chairs")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    if args.frame_counts:
        return time_per_frame_count(args.frame_counts, args.variants or ["hybrid", "frame_to_model"], args.out)
    variants = args.variants or (list(QUICK) if args.quick else list(VARIANTS))

    from vpdr.synth import SynthConfig, generate_sequence

    rows: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="bench_rgbd_") as tmp:
        specs = []
        if (SEVEN_SCENES / "camera-intrinsics.txt").exists():
            specs.append({"name": "7scenes_redkitchen_000-149", "kind": "7scenes", "path": str(SEVEN_SCENES)})
        else:
            logging.warning("7-Scenes not found at %s: synthetic chairs only", SEVEN_SCENES)
        for i in range(args.chairs):
            root = Path(tmp) / f"chair_{i}"
            meta = generate_sequence("chair", i, root / "seq", root / "gt", SynthConfig(), seed=0)
            specs.append({"name": f"synth_chair_{i}", "kind": "synth", "path": str(root),
                          "radius": meta["path_radius"]})
        args.out.parent.mkdir(parents=True, exist_ok=True)
        for spec in specs:
            for v in variants:
                rows += _in_fresh_process(run_tracking, spec, v)
                print(f"{spec['name']:28s} {v:26s} " + " ".join(f"{k}={rows[-1][k]}" for k in (
                    "seconds_per_frame", "rot_med_deg", "centre_med_m", "centre_med_rel", "tracked_fraction",
                    "peak_rss_mb", "load_avg")), file=sys.stderr, flush=True)
                _write(args.out, rows)
            rows += _in_fresh_process(run_fusion, spec)
            _write(args.out, rows)
    print(f"wrote {args.out} ({len(rows)} rows)", file=sys.stderr)


def time_per_frame_count(counts: list[int], variants: list[str], out: Path) -> None:
    """``tracking_time`` rows: one per frame count, method and frame size (see the module docstring)."""
    from vpdr.synth import SynthConfig, generate_sequence

    rows: list[dict] = []
    n_max = max(counts)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="bench_rgbd_time_") as tmp:
        for H, W in ((60, 80), (240, 320)):
            root = Path(tmp) / f"chair_{H}x{W}"
            arc = 20.0 * (n_max - 1)  # 20-degree steps: beyond what the trackers follow (<= 5-8)
            cfg = SynthConfig(height=H, width=W, n_frames=(n_max, n_max), max_step_deg=0.0, arc_deg=(arc, arc))
            meta = generate_sequence("chair", 0, root / "seq", root / "gt", cfg, seed=0)
            for n in counts:
                spec = {"name": f"synth_chair_0_{H}x{W}_step20", "kind": "synth", "path": str(root),
                        "radius": meta["path_radius"], "first": n}
                for v in variants:
                    rows += _in_fresh_process(run_tracking, spec, v, "tracking_time")
                    print(f"{spec['name']:28s} n={n:3d} {v:16s} " + " ".join(f"{k}={rows[-1][k]}" for k in (
                        "seconds_total", "seconds_per_frame", "tracked_fraction", "status", "load_avg")),
                        file=sys.stderr, flush=True)
                    _write(out, rows)
    print(f"wrote {out} ({len(rows)} rows)", file=sys.stderr)


def _write(path: Path, rows: list[dict]) -> None:
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


if __name__ == "__main__":
    main()
