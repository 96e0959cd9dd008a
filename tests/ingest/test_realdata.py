"""The real captures of ../shared/data through ingest and reconstruction, against their reference poses.

Skipped (with a message) when the captures are absent. The full 150-frame RedKitchen run and SfM on
its colour frames are in benchmarks/bench_realdata.py (results/bench/realdata.csv).
"""

import os

import numpy as np
import pytest

from vpdr.frames import FramesConfig
from vpdr.geometry import align_poses_sim3, c2w_to_w2c, camera_centre, geodesic_angle
from vpdr.ingest import detect_layout, ingest_sequence
from vpdr.io import sequence as seqio
from vpdr.reconstruct.pipeline import IMAGES, extract_sequence_frames, read_depth_frames

pytestmark = pytest.mark.shared_data
ALL = FramesConfig(max_frames=None, select_sharpest=False)


def test_templeSR_sfm_meets_target(shared_data, tmp_path):
    from vpdr.reconstruct.sfm import SfMConfig, run_sfm

    src = shared_data / "middlebury_templeSR"
    assert detect_layout(src) == "middlebury"
    s = ingest_sequence(src, tmp_path / "seq", tmp_path / "gt")
    assert s["n_frames"] == 16 and s["model"] == "PINHOLE"
    df = extract_sequence_frames(tmp_path / "seq", "rgb", tmp_path / "frames", ALL)
    K = np.asarray(df.attrs["K"])
    np.testing.assert_allclose(K, [[1520.4, 0, 302.32], [0, 1525.9, 246.87], [0, 0, 1]])
    # every default: a photo ring's uneven steps (step ratio 5.0) are not mistaken for a wrong model
    res = run_sfm(tmp_path / "frames" / IMAGES, tmp_path / "work", K, SfMConfig())
    assert res.ok and res.link_ratio > 0.2, (res.reason, res.link_ratio)
    assert res.ok, res.reason
    reg = res.registered
    assert reg.sum() >= 15
    gt = seqio.read_cameras(tmp_path / "gt" / "cameras.npz")
    al = align_poses_sim3(res.R[reg], res.T[reg], gt["R"][reg], gt["T"][reg])
    rot = np.degrees(geodesic_angle(al["R"], gt["R"][reg]))
    C, Cg = camera_centre(al["R"], al["T"]), camera_centre(gt["R"], gt["T"])
    radius = np.median(np.linalg.norm(Cg - Cg.mean(0), axis=1))
    assert np.median(rot) < 1.0, np.median(rot)
    assert np.median(np.linalg.norm(C - Cg[reg], axis=1)) < 0.01 * radius


@pytest.fixture(scope="module")
def kitchen(shared_data, tmp_path_factory):
    """RedKitchen frames 0..N-1 ingested (symlinks select the frames: ingest reads what is present)."""
    n = 60
    root = tmp_path_factory.mktemp("kitchen")
    src = root / "src"
    src.mkdir()
    full = shared_data / "7scenes_redkitchen_000-149"
    for p in full.iterdir():
        if not (p.name.startswith("frame-") and int(p.name[6:12]) >= n):
            os.symlink(p, src / p.name)
    s = ingest_sequence(src, root / "seq", root / "gt")
    return {"src": full, "root": root, "n": n, "summary": s}


def test_7scenes_ingest_matches_the_files(kitchen):
    s, root, full = kitchen["summary"], kitchen["root"], kitchen["src"]
    assert s["layout"] == "7scenes" and s["n_frames"] == kitchen["n"] and s["has_depth"]
    intr = seqio.read_intrinsics(root / "seq" / "intrinsics.json")
    np.testing.assert_allclose(intr["K"], [[585, 0, 320], [0, 585, 240], [0, 0, 1]])
    gt = seqio.read_cameras(root / "gt" / "cameras.npz")
    R, T = c2w_to_w2c(np.loadtxt(full / "frame-000037.pose.txt"))
    np.testing.assert_allclose(gt["R"][37], R)
    np.testing.assert_allclose(gt["T"][37], T)
    np.testing.assert_array_equal(
        seqio.read_rgb(root / "seq" / "rgb" / "000037.png"), seqio.read_rgb(full / "frame-000037.color.jpg")
    )
    d = seqio.read_depth_png(root / "seq" / "depth" / "000037.png")
    assert 0.5 < np.median(d[d > 0]) < 5.0  # metres


def test_7scenes_rgbd_tracking_meets_target(kitchen):
    from vpdr.reconstruct.rgbd import RGBDConfig, pose_errors, track_rgbd

    root = kitchen["root"]
    df = extract_sequence_frames(root / "seq", "rgbd", root / "frames", ALL)
    K = np.asarray(df.attrs["K"])
    images = np.stack([seqio.read_rgb(f) for f in seqio.list_frames(root / "frames" / IMAGES)])
    kept = df[df["selected"]].sort_values("frame")["source_frame"].to_numpy()
    depths = read_depth_frames(root / "seq", kept, images.shape[1:3])
    res = track_rgbd(images, depths, K, RGBDConfig(), name="redkitchen")
    assert res.status == "ok" and res.tracked.all(), res.reason
    gt = seqio.read_cameras(root / "gt" / "cameras.npz")
    # best rigid alignment, fitted on centres and on points one viewing distance along the camera axes
    e = pose_errors(
        res.R, res.T, gt["R"][kept], gt["T"][kept], axis_length=float(np.median(depths[depths > 0]))
    )
    assert e["rot_med_deg"] < 1.5, e["rot_med_deg"]
    assert e["centre_med"] < 0.03, e["centre_med"]
    # the default quality gate keeps this good hand-held track (the reference path itself is uneven)
    from vpdr.reconstruct.quality import QualityConfig, compute_quality, frame_agreement, gate

    agreement = frame_agreement(depths, K, res.R, res.T, images)
    q = compute_quality(len(kept), res.R, res.T, kept, D_conf=depths > 0, agreement=agreement)
    assert gate(q, QualityConfig()) == ("ok", ""), q
    assert q["min_frame_agreement"] > 0.6, q["min_frame_agreement"]


@pytest.mark.slow
def test_7scenes_colour_sfm_passes_the_default_checks(kitchen):
    """Hand-held video through SfM with every default: registered, accurate, and not reported as a
    wrong model (the earlier camera-step check called its uneven path a jump)."""
    from vpdr.reconstruct.quality import QualityConfig, compute_quality, gate
    from vpdr.reconstruct.rgbd import pose_errors
    from vpdr.reconstruct.sfm import SfMConfig, run_sfm

    root = kitchen["root"]
    df = extract_sequence_frames(root / "seq", "rgb", root / "frames_rgb", ALL)
    res = run_sfm(root / "frames_rgb" / IMAGES, root / "sfm", np.asarray(df.attrs["K"]), SfMConfig(threads=2))
    assert res.ok, res.reason
    reg = res.registered
    assert reg.mean() >= 0.9 and res.link_ratio > 0.2, (reg.mean(), res.link_ratio)
    gt = seqio.read_cameras(root / "gt" / "cameras.npz")
    e = pose_errors(res.R[reg], res.T[reg], gt["R"][reg], gt["T"][reg], with_scale=True, axis_length=1.5)
    assert e["rot_med_deg"] < 2.0, e["rot_med_deg"]
    q = compute_quality(len(reg), res.R[reg], res.T[reg], np.flatnonzero(reg), points_per_image=res.n_points3D[reg],
                        reprojection_error=res.mean_reprojection_error)
    assert gate(q, QualityConfig()) == ("ok", ""), q
