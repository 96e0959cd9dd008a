"""RGBD tracking against ground truth: real 7-Scenes RedKitchen and the synthetic chair; bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import open3d as o3d
import pytest

from vpdr.geometry import invert_pose, look_at, so3_log
from vpdr.io import sequence as seqio
from vpdr.reconstruct.fuse import fuse_pointcloud
from vpdr.reconstruct.rgbd import (
    RGBDConfig,
    check_rgbd_inputs,
    longest_tracked_run,
    pose_errors,
    track_rgbd,
    tracked_runs,
)

SEVEN_SCENES = Path(__file__).resolve().parents[3] / "shared" / "data" / "7scenes_redkitchen_000-149"


def load_7scenes(n: int = 150, stride: int = 1):
    """Colour, depth (metres), K and world-to-camera GT poses of RedKitchen frames 0..n-1."""
    if not (SEVEN_SCENES / "camera-intrinsics.txt").exists():
        pytest.skip(f"7-Scenes RedKitchen not found at {SEVEN_SCENES} (needs ../shared/data beside the repo)")
    ids = range(0, n, stride)
    colors = np.stack([seqio.read_rgb(SEVEN_SCENES / f"frame-{i:06d}.color.jpg") for i in ids])
    depths = np.stack([seqio.read_depth_png(SEVEN_SCENES / f"frame-{i:06d}.depth.png") for i in ids])
    depths[depths >= 65.0] = 0.0  # 65535 mm marks "no reading" in some 7-Scenes frames
    c2w = np.stack([np.loadtxt(SEVEN_SCENES / f"frame-{i:06d}.pose.txt") for i in ids])  # camera-to-world
    R, T = invert_pose(c2w[:, :3, :3], c2w[:, :3, 3])
    K = np.loadtxt(SEVEN_SCENES / "camera-intrinsics.txt")
    return colors, depths, K, R, T


@pytest.fixture(scope="module")
def redkitchen():
    return load_7scenes()


@pytest.mark.shared_data
@pytest.mark.parametrize("method", ["hybrid", "frame_to_model"])
def test_redkitchen_meets_target(redkitchen, method):
    colors, depths, K, R_gt, T_gt = redkitchen
    if method == "frame_to_model":  # the slower alternative: the first 60 frames are enough to check it
        colors, depths, R_gt, T_gt = colors[:60], depths[:60], R_gt[:60], T_gt[:60]
    res = track_rgbd(colors, depths, K, RGBDConfig(method=method), name="redkitchen")
    assert res.status == "ok" and res.tracked.all(), res.reason
    assert np.allclose(res.R[0], np.eye(3)) and np.allclose(res.T[0], 0)
    # Rigid alignment fitted on centres and on points one viewing distance along the camera axes
    # (centres alone leave the rotation about this nearly planar path free: pose_errors docstring).
    view = float(np.median(depths[depths > 0]))
    e = pose_errors(res.R, res.T, R_gt, T_gt, axis_length=view)
    assert e["rot_med_deg"] < 1.5, e["rot_med_deg"]
    assert e["centre_med"] < 0.03, e["centre_med"]


@pytest.fixture(scope="module")
def chair(tmp_path_factory):
    synth = pytest.importorskip("vpdr.synth")
    root = tmp_path_factory.mktemp("chair")
    meta = synth.generate_sequence("chair", 0, root / "seq", root / "gt", synth.SynthConfig(), seed=0)
    seq, gt = root / "seq", root / "gt"
    colors = np.stack([seqio.read_rgb(p) for p in seqio.list_frames(seq / seqio.RGB_DIR)])
    depths = np.stack([seqio.read_depth_png(p) for p in seqio.list_frames(seq / seqio.DEPTH_DIR)])
    K = seqio.read_intrinsics(seq / seqio.INTRINSICS)["K"]
    cams = seqio.read_cameras(gt / seqio.CAMERAS)
    res = track_rgbd(colors, depths, K, RGBDConfig(), name="chair_0")
    return {"colors": colors, "depths": depths, "K": K, "R": cams["R"], "T": cams["T"], "meta": meta,
            "gt": gt, "res": res}


def test_chair_meets_target(chair):
    res, r = chair["res"], chair["meta"]["path_radius"]
    assert res.method == "hybrid" and res.status == "ok", res.reason
    assert res.tracked.mean() >= 0.9
    e = pose_errors(res.R, res.T, chair["R"], chair["T"], mask=res.tracked)
    assert e["rot_med_deg"] < 2.0, e["rot_med_deg"]
    assert e["centre_med"] < 0.03 * r, (e["centre_med"], r)
    # The circular path constrains the rotation: the centres-only fit (the quality gate's) agrees.
    assert e["rot_med_deg_centres_only"] < 2.0 and e["centre_med_centres_only"] < 0.03 * r


def test_chair_fused_cloud_accuracy(chair):
    """Fused GT cloud from reconstructed poses and sensor depth vs the GT mesh: median < 2% of size."""
    res, depths = chair["res"], chair["depths"]
    pts, info = fuse_pointcloud(depths, (depths > 0).astype(np.float32), chair["K"], res.R, res.T)
    assert pts.shape == (30000, 3) and not info["with_replacement"]
    e = pose_errors(res.R, res.T, chair["R"], chair["T"], mask=res.tracked)
    pts_gt = e["s"] * pts @ e["R_a"].T + e["t"]  # into the canonical frame of the GT mesh
    mesh = o3d.io.read_triangle_mesh(str(chair["gt"] / seqio.MESH))
    V = np.asarray(mesh.vertices)
    size = float(np.linalg.norm(V.max(0) - V.min(0)))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    dist = scene.compute_distance(o3d.core.Tensor(pts_gt.astype(np.float32))).numpy()
    assert np.median(dist) < 0.02 * size, (np.median(dist), size)
    # The estimated up direction is the canonical z (the GT frame is z-up).
    assert (e["R_a"] @ info["up"])[2] > np.cos(np.radians(3))


def test_loop_closure_on_a_return_path(chair):
    """Out and back (frames 0..11, then 11..0): the return keyframes close loops with the outgoing ones."""
    idx = np.r_[np.arange(12), np.arange(11, -1, -1)]
    colors, depths = chair["colors"][idx], chair["depths"][idx]
    res = track_rgbd(colors, depths, chair["K"], name="return")
    assert res.status == "ok" and res.tracked.all()
    # Measured: 34 loop edges kept; median error 0.09 -> 0.04 deg, first-to-last 0.07 -> 0.03 deg.
    assert len(res.loop_closures) >= 5 and all(b - a >= 3 for a, b in res.loop_closures)
    e = pose_errors(res.R, res.T, chair["R"][idx], chair["T"][idx])
    assert e["rot_med_deg"] < 0.5 and e["centre_med"] < 0.01 * chair["meta"]["path_radius"]
    # The same view at both ends of the path gets the same pose.
    assert np.degrees(np.linalg.norm(so3_log(res.R[0] @ res.R[-1].T))) < 0.2


def test_tracking_failure_is_stated_not_raised(chair):
    """Featureless frames (flat grey wall): Open3D raises "Singular 6x6"; the sequence stops with a reason."""
    colors, depths = chair["colors"][:16].copy(), chair["depths"][:16].copy()
    colors[8:], depths[8:] = 128, 1.0
    for method in ("hybrid", "frame_to_model"):
        res = track_rgbd(colors, depths, chair["K"], RGBDConfig(method=method, max_consecutive_failures=4),
                         name="wall")
        assert res.status == "stopped"
        assert "tracking lost at frame 8" in res.reason and "singular 6x6" in res.reason
        assert res.tracked[:8].all() and not res.tracked[8:].any()
        assert np.isfinite(res.R).all() and np.isfinite(res.T).all()


@pytest.mark.parametrize("hw", [(240, 320), (236, 316), (60, 80)])
def test_model_ray_cast_on_frames_not_a_multiple_of_8(chair, hw):
    """Issue 16 item 4: Open3D's ray cast reads its 1/8-resolution range map at (x // 8, y // 8)
    but sizes it floor(H / 8) x floor(W / 8), so frames not a multiple of 8 read past it (60x80
    frames, 30x40 at working_scale 0.5: 4 frames tracked for > 15 minutes). Frame 0 fused, then
    ray-cast from its own pose: the rendered depth is the frame's depth in every row and column
    (a bottom-right crop keeps K; 30x40 frames are the full frames resized)."""
    from vpdr.reconstruct.rgbd import DEVICE, _FrameToModel, _resize

    H, W = hw
    colors, depths, K = chair["colors"][:1, :H, :W], chair["depths"][:1, :H, :W], chair["K"]
    if (H, W) == (60, 80):
        colors, depths, K = _resize(chair["colors"][:1], chair["depths"][:1], K, 0.25)
    cfg = RGBDConfig()
    f2m = _FrameToModel(colors, depths, K, cfg, o3d.core.Device(DEVICE))
    f2m.integrate(0, np.eye(4))
    f2m.model.update_frame_pose(0, o3d.core.Tensor(np.eye(4)))
    for _ in range(2):
        f2m.model.synthesize_model_frame(f2m.ray, 1.0, cfg.depth_min, cfg.depth_max, cfg.trunc_voxel_multiplier,
                                         False)
    ray = f2m.ray.get_data_as_image("depth").as_tensor().numpy()[..., 0][:H, :W]
    d = depths[0]
    near = (d > cfg.depth_min) & (d < 2.0)  # the chair and the floor near it (sensor noise grows with depth)
    both = near & (ray > 0)
    assert both.sum() > 0.8 * near.sum()
    # Measured (median |ray - depth|, metres): 240x320 0.015, its last 8 rows 0.012; 236x316 0.015 / 0.012;
    # 60x80 0.035 / 0.030 (sensor noise, 1 cm voxels, coarse pixels). The rows past the range map
    # are no worse than the frame.
    err = np.abs(ray - d)
    med_all, med_last = np.median(err[both]), np.median(err[H - 8:][both[H - 8:]])
    assert med_all < 5 * cfg.voxel_size, med_all
    assert both[H - 8:].sum() > 0.8 * near[H - 8:].sum() and med_last < 1.5 * med_all + 0.005, (med_last, med_all)


def test_frame_without_depth_is_predicted(chair):
    colors, depths = chair["colors"][:10], chair["depths"][:10].copy()
    depths[5] = 0.0
    res = track_rgbd(colors, depths, chair["K"], name="hole")
    assert res.status == "ok" and list(np.flatnonzero(~res.tracked)) == [5]
    assert "1 frames predicted" in res.reason and res.methods_used[5] == "predicted"
    e = pose_errors(res.R, res.T, chair["R"][:10], chair["T"][:10], mask=res.tracked)
    assert e["rot_med_deg"] < 2.0


@pytest.mark.parametrize("method", ["hybrid", "frame_to_model"])
def test_time_limit_keeps_what_was_tracked(chair, method):
    """A run out of time stops with the reason and keeps the frames tracked before (here: none
    after the first, with a zero limit)."""
    colors, depths = chair["colors"][:6], chair["depths"][:6]
    res = track_rgbd(colors, depths, chair["K"], RGBDConfig(method=method, timeout_s=0.0), name="slow")
    assert res.status == "stopped" and "RGBDConfig.timeout_s = 0 s at frame 1" in res.reason
    assert res.tracked[0] and not res.tracked[1:].any()


def _tiny_sequence(n=3, H=24, W=32, depth=1.5):
    rng = np.random.default_rng(0)
    colors = rng.integers(0, 255, (n, H, W, 3), dtype=np.uint8)
    depths = np.full((n, H, W), depth, np.float32)
    K = np.array([[30.0, 0, 15.5], [0, 30.0, 11.5], [0, 0, 1]])
    return colors, depths, K


def test_frame_counts_differ():
    colors, depths, K = _tiny_sequence(5)
    with pytest.raises(ValueError, match=r"seqA: 5 RGB frames but 4 depth frames"):
        track_rgbd(colors, depths[:4], K, name="seqA")


def test_all_zero_depth():
    colors, depths, K = _tiny_sequence()
    with pytest.raises(ValueError, match=r"seqB: depth is all zero"):
        track_rgbd(colors, depths * 0, K, name="seqB")


def test_depth_in_wrong_units():
    colors, depths, K = _tiny_sequence()
    # Metres written into the PNG where millimetres belong: read back 1000x too small.
    with pytest.raises(ValueError, match=r"seqC: median depth 0.0015 m .*millimetres"):
        track_rgbd(colors, depths / 1000, K, name="seqC")
    # Millimetres passed as metres: 1000x too large.
    with pytest.raises(ValueError, match=r"seqD: median depth 1500 m .*divide by 1000"):
        track_rgbd(colors, depths * 1000, K, name="seqD")
    check_rgbd_inputs(colors, depths, K, RGBDConfig(), "ok")  # plausible metres pass


def test_bad_shapes_and_method():
    colors, depths, K = _tiny_sequence()
    with pytest.raises(ValueError, match=r"seqE: RGB frames are \(24, 32\) but depth frames are \(12, 16\)"):
        track_rgbd(colors, depths[:, ::2, ::2], K, name="seqE")
    with pytest.raises(ValueError, match=r"at least 2 RGBD frames"):
        track_rgbd(colors[:1], depths[:1], K)
    with pytest.raises(ValueError, match=r"RGBDConfig.method"):
        track_rgbd(colors, depths, K, RGBDConfig(method="icp"))


def test_pose_errors_recovers_rigid_gauge():
    """Poses expressed in another world frame (a rigid gauge) have zero error after alignment."""
    rng = np.random.default_rng(1)
    az = np.linspace(0, 1.2, 20)
    eye = np.stack([2 * np.cos(az), 2 * np.sin(az), 0.5 + 0.01 * rng.normal(size=20)], 1)
    R, T = look_at(eye, np.zeros(3))
    Rh, _ = look_at(np.array([0.3, -1.0, 0.4]), np.array([1.0, 0.2, 0.0]))  # some rotation
    th = np.array([0.5, -0.2, 1.0])
    # g' = g o h^-1: world points move by h (X' = Rh X + th).
    R2 = R @ Rh.T
    T2 = T - (R2 @ th[:, None])[..., 0]
    e = pose_errors(R2, T2, R, T)
    assert e["rot_med_deg"] < 1e-6 and e["centre_med"] < 1e-9
    X = rng.normal(size=(5, 3))
    assert np.allclose(e["s"] * (X @ Rh.T + th) @ e["R_a"].T + e["t"], X)



def test_same_input_gives_the_same_tracking(chair):
    """Repeatability (issue 3): the same frames and config give the same poses, run after run.

    To float noise, not bit for bit: Open3D's hybrid odometry's last bits follow where its buffers
    sit in memory, single-threaded too, so they change with the process's history (measured on these
    12 frames: 10 fresh processes, with OMP_NUM_THREADS=1 or PYTHONHASHSEED=0 as well, gave up to
    1.0e-4 apart in R and 1.6e-4 m in T; README, repeatability). The bound is ten times that noise
    and 0.06 deg, far below any tracking error the other tests allow; the same frames must be tracked.
    """
    c, d, K = chair["colors"][:12], chair["depths"][:12], chair["K"]
    a, b = (track_rgbd(c, d, K, RGBDConfig(), name="chair_0") for _ in range(2))
    np.testing.assert_array_equal(a.tracked, b.tracked)
    np.testing.assert_allclose(a.R, b.R, rtol=0, atol=1e-3)
    np.testing.assert_allclose(a.T, b.T, rtol=0, atol=1e-3)  # metres


def test_tracking_gaps_split_the_path_and_the_longest_piece_is_kept():
    t = np.array([1, 1, 1, 0, 0, 1, 1, 1, 1, 0, 1], bool)
    assert tracked_runs(t) == [(0, 2), (5, 8), (10, 10)]
    np.testing.assert_array_equal(np.flatnonzero(longest_tracked_run(t)), [5, 6, 7, 8])
    assert tracked_runs(np.ones(4, bool)) == [(0, 3)] and longest_tracked_run(np.ones(4, bool)).all()
    assert tracked_runs(np.zeros(3, bool)) == [] and not longest_tracked_run(np.zeros(3, bool)).any()
    # equal pieces: the first one (it holds frame 0, the world frame)
    np.testing.assert_array_equal(np.flatnonzero(longest_tracked_run([1, 1, 0, 1, 1])), [0, 1])


def _bench_chair(index: int, root: Path):
    """A chair walk-around of the learning bench (flat light, no shadows, 7-13 deg steps): frames,
    depth (metres), K and the true cameras."""
    synth = pytest.importorskip("vpdr.synth")
    cfg = synth.SynthConfig(n_frames=(30, 36), ambient=1.0, shadows=False, max_step_deg=0.0)
    synth.generate_sequence("chair", index, root / "seq", root / "gt", cfg, seed=0)
    colors = np.stack([seqio.read_rgb(p) for p in seqio.list_frames(root / "seq" / seqio.RGB_DIR)])
    depths = np.stack([seqio.read_depth_png(p) for p in seqio.list_frames(root / "seq" / seqio.DEPTH_DIR)])
    K = seqio.read_intrinsics(root / "seq" / seqio.INTRINSICS)["K"]
    return colors, depths, K, seqio.read_cameras(root / "gt" / seqio.CAMERAS)


def _step_errors_deg(cams, res, frames):
    from vpdr.metrics.pose import relative_pose_errors

    steps = np.stack([np.arange(len(frames) - 1), np.arange(1, len(frames))], 1)
    return relative_pose_errors(cams["R"][frames], cams["T"][frames], res.R, res.T, pairs=steps)[0]


def test_a_first_step_from_rest_that_converges_wrong_is_registered_again(tmp_path):
    """The first step has no motion to start from (RGBDConfig.first_step_retry).

    The bench's chair 27 is one whose first step, registered from the identity, converged 4.1 deg
    and 8 cm off on the developers' machine while every later step was within 0.1 deg, and the
    quality gate then excluded the sequence (frames 0-1 agree on 26% of their depth and colour).
    Whatever the start does on another machine, the default tracker must get the first step right
    and the gate must keep the start.
    """
    from vpdr.reconstruct.quality import QualityConfig, frame_agreement

    colors, depths, K, cams = _bench_chair(27, tmp_path)
    n = 6
    colors, depths = colors[:n], depths[:n]
    res = track_rgbd(colors, depths, K, RGBDConfig(), name="chair_27")
    assert res.tracked.all()
    e_R = _step_errors_deg(cams, res, np.arange(n))
    assert e_R.max() < 0.5, e_R  # degrees, every step (the first included)
    C, C_gt = invert_pose(res.R[:2], res.T[:2])[1], invert_pose(cams["R"][:2], cams["T"][:2])[1]
    step, step_gt = C[1] - C[0], C_gt[1] - C_gt[0]
    assert abs(np.linalg.norm(step) - np.linalg.norm(step_gt)) < 0.01  # metres
    agree = frame_agreement(depths, K, res.R, res.T, colors)
    assert agree[0] >= QualityConfig().min_frame_agreement, agree


def test_a_view_of_the_far_room_is_still_tracked(tmp_path):
    """Fitness counts the pixels with depth in range (RGBDConfig.min_fitness).

    The bench's chair 6 turns to the far side of the room near the end of its path: at frames
    26-28, 32-48% of the pixels lie beyond depth_max (4 m), and hybrid odometry's fitness over all
    pixels was 0.23-0.29 at the true pose; the tracker used to reject those frames and lose the
    rest of the video (8 of 34 frames). Every frame must be tracked and every step right.
    """
    colors, depths, K, cams = _bench_chair(6, tmp_path)
    frames = np.arange(20, len(colors))
    far = (depths[frames] > RGBDConfig().depth_max).mean((1, 2))
    assert far.max() > 0.35, far  # the view this test is about (the generator's, not Open3D's)
    res = track_rgbd(colors[frames], depths[frames], K, RGBDConfig(), name="chair_6")
    assert res.tracked.all(), res.reason
    e_R = _step_errors_deg(cams, res, frames)
    assert e_R.max() < 0.5, e_R
