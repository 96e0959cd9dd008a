"""Per-sequence reconstruction stages as the workflow runs them: frames -> (K, g, D) store ->
quality verdict. Each function takes paths and stage configs and writes exactly its outputs.

A sequence that cannot be reconstructed (COLMAP registers too little, tracking stops, bad input
that is detected late) still gets a store -- with zero frames and the reason in its quality
attributes -- so the workflow completes and the quality report names the problem. Input that
is wrong in a way the user must fix (unreadable video, depth in the wrong units, frame counts
that differ) raises ``ValueError`` naming the sequence and the fix; the rule's log has it, and
the other sequences' jobs are unaffected (Snakemake ``--keep-going``).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pandas as pd

from vpdr.frames import FramesConfig, extract_frames, read_frame_index
from vpdr.io import SequenceData, open_store, write_store
from vpdr.io import sequence as seqio
from vpdr.reconstruct.quality import (
    QualityConfig,
    compute_quality,
    errors_against_ground_truth,
    frame_agreement,
    gate,
)

log = logging.getLogger(__name__)

IMAGES = "images"
INDEX = "frames.parquet"
INTRINSICS = "intrinsics.json"
FAILURE = "failure.json"


def record_failure(out_dir, reason: str) -> None:
    """Mark a stage's output folder as failed with a reason (read by the next stage).

    Bad input of one sequence must not take the workflow down: the failure travels down the DAG
    to the quality report, where the sequence is excluded with this reason.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / FAILURE).write_text(json.dumps({"reason": reason}) + "\n")
    log.error("%s", reason)


def read_failure(folder) -> str | None:
    f = Path(folder) / FAILURE
    return json.loads(f.read_text())["reason"] if f.exists() else None


def failed_store(store_path, category: str, sequence: str, modality: str, reason: str) -> dict:
    """An empty store whose quality attributes carry the failure (the DAG stays whole)."""
    source, units = ("colmap", "sfm-units") if modality == "rgb" else ("kinectfusion", "metres")
    q = {"method": source, "n_input_frames": 0, "n_registered": 0, "registered_fraction": 0.0,
         "failure": reason}
    _failed_store(store_path, category, sequence, source, units, 1, 1, q)
    return q


def extract_sequence_frames(seq_dir, modality: str, out_dir, cfg: FramesConfig) -> pd.DataFrame:
    """Frames of one input sequence at the working resolution.

    RGB sequences read ``video.mp4`` (else ``rgb/``); RGBD sequences read ``rgb/`` (their depth
    frames are matched by source frame number later).

    Writes ``out_dir/images/000000.png...``, ``out_dir/frames.parquet`` and, when the sequence
    has ``intrinsics.json``, the scaled ``out_dir/intrinsics.json``.
    """
    seq_dir, out_dir = Path(seq_dir), Path(out_dir)
    video = seq_dir / seqio.VIDEO
    if modality == "rgb" and video.exists():
        source = video
    elif (seq_dir / seqio.RGB_DIR).is_dir():
        source = seq_dir / seqio.RGB_DIR
    elif video.exists():
        source = video
    else:
        raise ValueError(f"{seq_dir}: no {seqio.VIDEO} and no {seqio.RGB_DIR}/ folder; put the video or "
                         "the frames there (see README, 'Data layout')")
    intr_path = seq_dir / seqio.INTRINSICS
    intr = seqio.read_intrinsics(intr_path) if intr_path.exists() else None
    if modality == "rgbd" and intr is None:
        raise ValueError(f"{intr_path}: RGBD sequences need their intrinsics (fx, fy, cx, cy)")
    out_dir.mkdir(parents=True, exist_ok=True)
    return extract_frames(source, out_dir / IMAGES, intr, cfg, index_path=out_dir / INDEX,
                          intrinsics_path=out_dir / INTRINSICS if intr is not None else None)


def _read_frames(frames_dir: Path) -> tuple[np.ndarray, pd.DataFrame, np.ndarray | None]:
    index = read_frame_index(frames_dir / INDEX)
    kept = index[index["selected"]].sort_values("frame")
    files = seqio.list_frames(frames_dir / IMAGES)
    if len(files) != len(kept):
        raise ValueError(f"{frames_dir}: {len(files)} images but the frame index lists {len(kept)}; "
                         "rerun extract_frames")
    images = np.stack([seqio.read_rgb(f) for f in files])
    K = None
    if (frames_dir / INTRINSICS).exists():
        K = seqio.read_intrinsics(frames_dir / INTRINSICS)["K"]
    return images, kept, K


def _failed_store(store_path, category, sequence, source, units, H, W, quality) -> None:
    z = np.zeros
    write_store(store_path, SequenceData(
        K=z((0, 3, 3)), R=z((0, 3, 3)), T=z((0, 3)), D=z((0, H, W), np.float32),
        D_conf=z((0, H, W), np.float32), images=z((0, H, W, 3), np.uint8), frame_ids=z((0,), np.int64),
        category=category, sequence=sequence, source=source, units=units, quality=quality))


def reconstruct_rgb(frames_dir, store_path, work_dir, category: str, sequence: str, sfm_cfg, dense_cfg,
                    log_path=None) -> dict:
    """COLMAP SfM + CPU multi-view dense depth -> store (SfM units). Returns the quality dict."""
    from vpdr.reconstruct.dense import dense_depth
    from vpdr.reconstruct.sfm import run_sfm

    frames_dir, work_dir = Path(frames_dir), Path(work_dir)
    images, kept, K = _read_frames(frames_dir)
    N, H, W = images.shape[:3]
    source_frames = kept["source_frame"].to_numpy()
    res = run_sfm(frames_dir / IMAGES, work_dir, K, sfm_cfg, log_path=log_path, source_frames=source_frames)
    reg = np.asarray(res.registered, bool)
    q = compute_quality(N, res.R[reg], res.T[reg], source_frames[reg],
                        points_per_image=res.n_points3D[reg] if reg.any() else None,
                        reprojection_error=res.mean_reprojection_error, n_models=res.n_models)
    q.update(link_ratio=res.link_ratio, aim_deg=res.aim_deg, weakest_link="-".join(res.weakest_link),
             step_ratio=res.step_ratio,
             sfm_breaks="; ".join("-".join(b) for b in res.breaks), sfm_trimmed="; ".join(res.trimmed),
             method="colmap", mapper=res.mapper, matching=res.matching, sfm_status=res.status,
             other_model_sizes=list(res.other_model_sizes), timings=res.timings,
             attempts=len(res.attempts), sfm_recipe=res.recipe, sfm_masks=res.masks,
             sfm_attempts=[_clean(a) for a in res.attempts])
    if not res.ok or reg.sum() < 2:
        q["failure"] = f"SfM failed: {res.reason or 'fewer than 2 frames registered'}"
        log.warning("%s/%s: %s", category, sequence, q["failure"])
        _failed_store(store_path, category, sequence, "colmap", "sfm-units", H, W, q)
        return q
    Kr = np.asarray(res.K, np.float64)
    D, conf = dense_depth(images[reg], Kr, res.R[reg], res.T[reg], res.points3D, dense_cfg)
    q["depth_coverage"] = float((conf > 0).mean())
    write_store(store_path, SequenceData(
        K=np.repeat(Kr[None], reg.sum(), 0), R=res.R[reg], T=res.T[reg], D=D.astype(np.float32),
        D_conf=conf.astype(np.float32), images=images[reg], frame_ids=source_frames[reg],
        category=category, sequence=sequence, source="colmap", units="sfm-units", quality=q))
    return q


def read_depth_frames(seq_dir, source_frames: np.ndarray, shape_hw: tuple[int, int]) -> np.ndarray:
    """Depth of the given source frames of an RGBD sequence, resized (nearest) to ``shape_hw``.

    With OpenCV distortion in ``intrinsics.json`` the depth maps (registered to the colour frames)
    are undistorted like the colour frames (:func:`vpdr.frames.source_camera`), nearest-neighbour.
    """
    import cv2

    from vpdr.frames import source_camera

    seq_dir = Path(seq_dir)
    depth_files = seqio.list_frames(seq_dir / seqio.DEPTH_DIR) if (seq_dir / seqio.DEPTH_DIR).is_dir() else []
    rgb_files = seqio.list_frames(seq_dir / seqio.RGB_DIR) if (seq_dir / seqio.RGB_DIR).is_dir() else []
    if not depth_files:
        raise ValueError(f"{seq_dir}: RGBD sequence without a {seqio.DEPTH_DIR}/ folder of depth PNGs")
    if rgb_files and len(depth_files) != len(rgb_files):
        raise ValueError(f"{seq_dir}: {len(rgb_files)} RGB frames but {len(depth_files)} depth frames; "
                         "each rgb/NNNNNN.png needs its depth/NNNNNN.png")
    H, W = shape_hw
    intr = seqio.read_intrinsics(seq_dir / seqio.INTRINSICS) if (seq_dir / seqio.INTRINSICS).exists() else None
    maps_hw = None  # the colour frames were undistorted: the depth registered to them must be too
    out = []
    for f in source_frames:
        d = seqio.read_depth_png(depth_files[int(f)])
        if intr is not None and intr["model"] == "OPENCV":
            if maps_hw is None or maps_hw[1] != d.shape:
                maps_hw = (source_camera(intr, d.shape, depth_files[int(f)])[0], d.shape)
            if maps_hw[0] is not None:
                d = cv2.remap(d, *maps_hw[0], cv2.INTER_NEAREST)
        if d.shape != (H, W):
            d = cv2.resize(d, (W, H), interpolation=cv2.INTER_NEAREST)
        out.append(d)
    return np.stack(out)


def reconstruct_rgbd(seq_dir, frames_dir, store_path, category: str, sequence: str, rgbd_cfg) -> dict:
    """RGBD tracking (Open3D) -> store with the sensor depth (metres). Returns the quality dict."""
    from vpdr.reconstruct.rgbd import longest_tracked_run, track_rgbd, tracked_runs

    images, kept, K = _read_frames(Path(frames_dir))
    N, H, W = images.shape[:3]
    source_frames = kept["source_frame"].to_numpy()
    depths = read_depth_frames(seq_dir, source_frames, (H, W))
    name = f"{category}/{sequence}"
    res = track_rgbd(images, depths, K, rgbd_cfg, name=name)
    ok = np.asarray(res.tracked, bool)
    runs = tracked_runs(ok)
    if len(runs) > 1:  # the pieces on either side of a tracking gap are not tied together: keep one
        ok = longest_tracked_run(ok)
        a, b = runs[[r[1] - r[0] for r in runs].index(int(ok.sum()) - 1)]
        gap_note = (f"tracking gaps split the path into {len(runs)} pieces {runs}; kept frames {a}-{b} "
                    f"(the longest), dropped {int(res.tracked.sum() - ok.sum())} tracked frames")
        log.warning("%s: %s", name, gap_note)
    else:
        gap_note = ""
    agreement = frame_agreement(depths[ok], K, res.R[ok], res.T[ok], images[ok]) if ok.sum() >= 2 else None
    q = compute_quality(N, res.R[ok], res.T[ok], source_frames[ok], D_conf=(depths[ok] > 0), agreement=agreement)
    q.update(method="kinectfusion", tracker=res.method, rgbd_status=res.status, timings=res.timings,
             loop_closures=len(res.loop_closures))
    if res.status != "ok" and ok.sum() < 2:
        q["failure"] = f"RGBD tracking stopped: {res.reason}"
        _failed_store(store_path, category, sequence, "kinectfusion", "metres", H, W, q)
        return q
    if res.reason or gap_note:
        q["tracking_note"] = "; ".join(x for x in (res.reason, gap_note) if x)
    q["tracking_pieces"] = len(runs)
    write_store(store_path, SequenceData(
        K=np.repeat(K[None], ok.sum(), 0), R=res.R[ok], T=res.T[ok], D=depths[ok].astype(np.float32),
        D_conf=(depths[ok] > 0).astype(np.float32), images=images[ok], frame_ids=source_frames[ok],
        category=category, sequence=sequence, source="kinectfusion", units="metres", quality=q))
    return q


def assess_store(store_path, out_json, cfg: QualityConfig, category: str, sequence: str,
                 ground_truth=None) -> dict:
    """Quality verdict of one reconstructed store (+ errors against ground truth when given).

    Writes ``out_json`` with ``category, sequence, method, status, reason`` and every figure.
    """
    s = open_store(store_path)
    q = dict(s.attrs.get("quality", {}))
    status, reason = gate(q, cfg, failure=q.get("failure"))
    row = {"category": category, "sequence": sequence, "method": q.get("method", s.attrs["source"]),
           "status": status, "reason": reason, **{k: v for k, v in q.items() if _scalar(v)}}
    if q.get("sfm_attempts"):  # every run of the SfM fallback ladder, for the report
        row["sfm_attempts"] = q["sfm_attempts"]
    # ground truth: the generator's (cameras.npz + frames.npz), or a user capture's reference poses
    # (cameras.npz only, written by the ingest rule; an empty folder when the capture has none)
    if ground_truth is not None and len(s) >= 3 and (Path(ground_truth) / seqio.CAMERAS).exists():
        gt = seqio.read_cameras(Path(ground_truth) / seqio.CAMERAS)
        poses = s.poses()
        gt_depth = gt_mask = None
        if (Path(ground_truth) / seqio.FRAMES).exists():
            with np.load(Path(ground_truth) / seqio.FRAMES) as fz:
                gt_depth, gt_mask = fz["depth"], fz["mask"]
        D = s["D"][...]
        has_depth = np.isfinite(D) & (D > 0)
        view_depth = float(np.median(D[has_depth])) if has_depth.any() else None
        if gt_depth is not None and D.shape[1:] != gt_depth.shape[1:]:
            gt_depth = gt_mask = None  # working resolution differs from the render: poses only
        row.update(errors_against_ground_truth(
            poses["R"], poses["T"], poses["frame_ids"], gt["R"], gt["T"], metric=s.metric_scale,
            D=D if gt_depth is not None else None, gt_depth=gt_depth, gt_mask=gt_mask, view_depth=view_depth))
    Path(out_json).write_text(json.dumps(_clean(row), indent=2) + "\n")
    log.info("%s/%s: %s %s", category, sequence, status, reason)
    return row


def _scalar(v) -> bool:
    return isinstance(v, (int, float, str, bool)) or v is None


def _clean(d: dict) -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, float) and not np.isfinite(v):
            v = None
        elif isinstance(v, np.generic):
            v = v.item()
        out[k] = v
    return out


QUALITY_COLUMNS = ["category", "sequence", "method", "registered_fraction", "rot_err_med_deg",
                   "centre_err_med_rel", "status", "reason", "attempts"]


def quality_report(json_files, out_csv) -> pd.DataFrame:
    """Dataset-wide quality table (one row per sequence; the key columns first)."""
    rows = [json.loads(Path(f).read_text()) for f in json_files]
    for r in rows:
        # one text cell per sequence: each attempt's recipe, verdict and reason, in order
        attempts = r.pop("sfm_attempts", None) or []
        r["attempt_log"] = " | ".join(
            f"{i + 1}. {a['recipe']}: {a['status']}, {a['registered']}/{a['n_frames']} registered"
            + (f" ({a['reason']})" if a.get("reason") else "") for i, a in enumerate(attempts))
    df = pd.DataFrame(rows)
    for c in QUALITY_COLUMNS:
        if c not in df:
            df[c] = np.nan
    df = df[QUALITY_COLUMNS + [c for c in df.columns if c not in QUALITY_COLUMNS]]
    Path(out_csv).parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(out_csv, index=False)
    return df


def fuse_store_cloud(store_path, out_ply, cfg, ground_truth=None) -> dict:
    """Ground-truth point cloud of one reconstructed sequence (issue: merge depth, isolate the
    object, 3*10^4 points, Laplacian filter) -> PLY, in the store's world frame and units.

    With ground truth (synthetic data), the cloud's accuracy (median distance of fused points to
    the GT mesh, after moving the cloud into the GT frame with the cameras' Sim(3) alignment)
    and completeness are returned relative to the object size.
    """
    from vpdr.reconstruct.fuse import fuse_pointcloud, write_ply

    s = open_store(store_path)
    if len(s) < 2:
        # a failed reconstruction (excluded by the quality gate): an empty cloud keeps the DAG whole
        reason = s.attrs["quality"].get("failure", "fewer than 2 frames")
        log.warning("%s: nothing to fuse (%s); writing an empty cloud", store_path, reason)
        Path(out_ply).write_text("ply\nformat ascii 1.0\nelement vertex 0\nproperty double x\n"
                                 "property double y\nproperty double z\nend_header\n")
        return {"n_points": 0, "failure": reason}
    P = s.poses()
    pts, info = fuse_pointcloud(s["D"][...], s["D_conf"][...], P["K"], P["R"], P["T"], cfg)
    write_ply(out_ply, pts)
    out = {"n_points": len(pts), "path_radius": float(info["path_radius"])}
    if ground_truth is not None:
        out.update(cloud_errors_against_ground_truth(pts, P, ground_truth, metric=s.metric_scale))
    return out


def cloud_errors_against_ground_truth(pts, poses: dict, ground_truth, metric: bool) -> dict:
    """Accuracy / completeness of a fused cloud against the GT mesh, relative to the object size."""
    import open3d as o3d
    from scipy.spatial import cKDTree

    from vpdr.geometry import align_poses_sim3

    gt_dir = Path(ground_truth)
    gt = seqio.read_cameras(gt_dir / seqio.CAMERAS)
    idx = poses["frame_ids"]
    al = align_poses_sim3(poses["R"], poses["T"], gt["R"][idx], gt["T"][idx], with_scale=not metric)
    X = al["s"] * pts @ al["R_a"].T + al["t"]  # into the GT (canonical) frame, metres
    mesh = o3d.t.io.read_triangle_mesh(str(gt_dir / seqio.MESH))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(mesh)
    dist = scene.compute_distance(o3d.core.Tensor(X.astype(np.float32))).numpy()
    gt_pts = np.asarray(o3d.io.read_point_cloud(str(gt_dir / seqio.POINTS)).points)
    size = float(np.linalg.norm(gt_pts.max(0) - gt_pts.min(0)))
    d_gt, _ = cKDTree(X).query(gt_pts, k=1)
    return {"cloud_accuracy_med_rel": float(np.median(dist) / size),
            "cloud_completeness_med_rel": float(np.median(d_gt) / size),
            "object_size": size}
