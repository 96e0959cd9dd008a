"""Reconstruction on the real captures of ../shared/data against their reference poses.

Run from the repository root (prefix with ``nice`` on a shared machine)::

    python benchmarks/bench_realdata.py [--out results/bench/realdata.csv] [--data ../shared/data]
        [--rgbd-methods hybrid,frame_to_model] [--frames 150] [--sfm-7scenes] [--threads 2]

Every capture goes through the user's path: :func:`vpdr.ingest.ingest_sequence` ->
:func:`vpdr.reconstruct.pipeline.extract_sequence_frames` -> SfM (:func:`run_sfm`) or RGBD
tracking (:func:`track_rgbd`), then the errors after the best Sim(3) (SfM) or rigid (RGBD)
alignment to the reference. Rows (``case`` column):

- ``templeSR_sfm``: Middlebury templeSR, 16 photos, fixed calibration, default checks.
  Targets: >= 15/16, < 1 deg, < 1% of the ring radius.
- ``redkitchen_rgbd_<method>``: 7-Scenes RedKitchen frames 0..F-1. Targets: < 1.5 deg, < 3 cm.
- ``redkitchen_sfm`` (``--sfm-7scenes``): the colour frames alone through SfM with the nominal K.
  Targets: >= 90% registered, < 2 deg (after Sim(3)).

Every row also says whether the default ground-truth-free checks keep the sequence (``status``,
``gate``): SfM's ``link_ratio`` (weakest consecutive pair), RGBD's ``min_frame_agreement``.
"""

from __future__ import annotations

import argparse
import csv
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from vpdr.frames import FramesConfig
from vpdr.geometry import align_poses_sim3, camera_centre, geodesic_angle
from vpdr.ingest import ingest_sequence
from vpdr.io import sequence as seqio
from vpdr.reconstruct.pipeline import IMAGES, extract_sequence_frames, read_depth_frames
from vpdr.reconstruct.quality import QualityConfig, compute_quality, frame_agreement, gate

REPO = Path(__file__).resolve().parents[1]


def pose_errors(R, T, R_gt, T_gt, with_scale: bool, axis_length: float | None = None) -> dict:
    """Median rotation (deg) and centre errors after aligning (R, T) to the reference.

    ``axis_length`` None: the Sim(3)/rigid fit on camera centres (``align_poses_sim3``; right for a
    ring). Else the fit also uses points ``axis_length`` along each camera axis
    (:func:`vpdr.reconstruct.rgbd.pose_errors`): on the short, nearly planar 7-Scenes path the
    centres alone leave the rotation about the path free (~6.5 deg of alignment "error").
    """
    if axis_length is not None:
        from vpdr.reconstruct.rgbd import pose_errors as axis_errors

        e = axis_errors(R, T, R_gt, T_gt, with_scale=with_scale, axis_length=axis_length)
        C_gt = camera_centre(R_gt, T_gt)
        radius = float(np.median(np.linalg.norm(C_gt - C_gt.mean(0), axis=1)))
        return {
            "rot_err_med_deg": e["rot_med_deg"],
            "rot_err_max_deg": float(np.max(e["rot_deg"])),
            "centre_err_med": e["centre_med"],
            "centre_err_med_rel": e["centre_med"] / radius,
            "path_radius": radius,
            "rot_err_med_deg_centres_only": e["rot_med_deg_centres_only"],
        }
    al = align_poses_sim3(R, T, R_gt, T_gt, with_scale=with_scale)
    rot = np.degrees(np.asarray(geodesic_angle(al["R"], R_gt)))
    C, C_gt = camera_centre(al["R"], al["T"]), camera_centre(R_gt, T_gt)
    d = np.linalg.norm(C - C_gt, axis=1)
    radius = float(np.median(np.linalg.norm(C_gt - C_gt.mean(0), axis=1)))
    return {
        "rot_err_med_deg": float(np.median(rot)),
        "rot_err_max_deg": float(rot.max()),
        "centre_err_med": float(np.median(d)),
        "centre_err_med_rel": float(np.median(d) / radius),
        "path_radius": radius,
    }


def _subset(src: Path, dst: Path, n: int) -> Path:
    """Symlink the first n frames of a 7-Scenes folder (ingest reads whatever frames are present)."""
    dst.mkdir(parents=True, exist_ok=True)
    for p in src.iterdir():
        if p.name.startswith("frame-") and int(p.name[6:12]) >= n:
            continue
        os.symlink(p, dst / p.name)
    return dst


def run_sfm_case(case, seq, gt, work, threads, axis_length=None) -> dict:
    from vpdr.reconstruct.sfm import SfMConfig, run_sfm

    df = extract_sequence_frames(
        seq, "rgb", work / "frames", FramesConfig(max_frames=None, select_sharpest=False)
    )
    K = np.asarray(df.attrs["K"])
    t0 = time.perf_counter()
    res = run_sfm(
        work / "frames" / IMAGES, work / "sfm", K, SfMConfig(threads=threads)
    )
    wall = time.perf_counter() - t0
    g = seqio.read_cameras(gt / seqio.CAMERAS)
    reg = np.asarray(res.registered, bool)
    row = {
        "case": case,
        "method": f"colmap-{res.mapper}",
        "n_frames": len(reg),
        "registered": int(reg.sum()),
        "status": res.status,
        "reason": res.reason,
        "seconds": wall,
        "step_ratio": res.step_ratio,
        "link_ratio": res.link_ratio,
    }
    if reg.sum() >= 3:
        row.update(
            pose_errors(
                res.R[reg], res.T[reg], g["R"][reg], g["T"][reg], with_scale=True, axis_length=axis_length
            )
        )
    return row


def run_rgbd_case(case, seq, gt, work, method) -> dict:
    from vpdr.reconstruct.rgbd import RGBDConfig, track_rgbd

    df = extract_sequence_frames(
        seq, "rgbd", work / "frames", FramesConfig(max_frames=None, select_sharpest=False)
    )
    K = np.asarray(df.attrs["K"])
    files = seqio.list_frames(work / "frames" / IMAGES)
    images = np.stack([seqio.read_rgb(f) for f in files])
    kept = df[df["selected"]].sort_values("frame")["source_frame"].to_numpy()
    depths = read_depth_frames(seq, kept, images.shape[1:3])
    t0 = time.perf_counter()
    res = track_rgbd(images, depths, K, RGBDConfig(method=method), name=case)
    wall = time.perf_counter() - t0
    g = seqio.read_cameras(gt / seqio.CAMERAS)
    ok = np.asarray(res.tracked, bool)
    q = compute_quality(len(ok), res.R[ok], res.T[ok], kept[ok], D_conf=depths[ok] > 0,
                        agreement=frame_agreement(depths[ok], K, res.R[ok], res.T[ok], images[ok]))
    row = {
        "case": case,
        "method": method,
        "n_frames": len(ok),
        "registered": int(ok.sum()),
        "status": res.status,
        "reason": res.reason,
        "seconds": wall,
        "min_frame_agreement": q.get("min_frame_agreement", float("nan")),
        "path_instability": q["path_instability"],
        "gate": "|".join(gate(q, QualityConfig())),
    }
    if ok.sum() >= 3:
        view = float(np.median(depths[depths > 0]))  # one viewing distance along each camera axis
        row.update(
            pose_errors(
                res.R[ok], res.T[ok], g["R"][kept][ok], g["T"][kept][ok], with_scale=False, axis_length=view
            )
        )
    return row


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(REPO / "results" / "bench" / "realdata.csv"))
    ap.add_argument(
        "--data", default=os.environ.get("VPDR_SHARED_DATA", str(REPO.parent / "shared" / "data"))
    )
    ap.add_argument("--rgbd-methods", default="hybrid,frame_to_model")
    ap.add_argument("--frames", type=int, default=150, help="7-Scenes frames 0..F-1")
    ap.add_argument("--sfm-7scenes", action="store_true", help="also SfM on the 7-Scenes colour frames")
    ap.add_argument("--skip-temple", action="store_true")
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args(argv)
    data = Path(a.data)
    if not data.is_dir():
        raise SystemExit(f"{data}: real captures not found (set --data or VPDR_SHARED_DATA)")
    rows = []
    with tempfile.TemporaryDirectory(prefix="vpdr_realdata_") as tmp:
        tmp = Path(tmp)
        if not a.skip_temple:
            w = tmp / "temple"
            ingest_sequence(data / "middlebury_templeSR", w / "seq", w / "gt")
            rows.append(run_sfm_case("templeSR_sfm", w / "seq", w / "gt", w, a.threads))
        w = tmp / "kitchen"
        src = _subset(data / "7scenes_redkitchen_000-149", w / "src", a.frames)
        ingest_sequence(src, w / "seq", w / "gt")
        for m in [m for m in a.rgbd_methods.split(",") if m]:
            rows.append(run_rgbd_case(f"redkitchen_rgbd_{m}", w / "seq", w / "gt", w / m, m))
        if a.sfm_7scenes:
            rows.append(
                run_sfm_case("redkitchen_sfm", w / "seq", w / "gt", w / "sfm", a.threads, axis_length=1.5)
            )  # ~ the median Kinect depth of the scene (m)
    load = os.getloadavg()[0]
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    cols = [
        "case",
        "method",
        "n_frames",
        "registered",
        "rot_err_med_deg",
        "rot_err_max_deg",
        "centre_err_med",
        "centre_err_med_rel",
        "rot_err_med_deg_centres_only",
        "path_radius",
        "step_ratio",
        "link_ratio",
        "min_frame_agreement",
        "path_instability",
        "status",
        "reason",
        "gate",
        "seconds",
        "load1",
    ]
    with open(out, "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=cols)
        wr.writeheader()
        for r in rows:
            wr.writerow({**{c: "" for c in cols}, **r, "load1": load})


if __name__ == "__main__":
    main()
