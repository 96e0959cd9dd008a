"""Turntable captures against their ground truth: poses on the masks, a static room, the turn steps."""

from __future__ import annotations

import json

import cv2
import numpy as np
import open3d as o3d
import pytest
from conftest import tiny_config

from vpdr.geometry import (
    camera_centre,
    depth_to_points,
    geodesic_angle,
    invert_pose,
    so3_log,
    transform_points,
)
from vpdr.io import sequence as seqio
from vpdr.synth import generate_sequence
from vpdr.synth.generate import intrinsics_from_fov, make_instance_for, make_rng
from vpdr.synth.path import rot_z, turntable
from vpdr.synth.scene import OBJECT_ID, build_scene

CATS = ("car", "chair")


@pytest.fixture(scope="module")
def turntables(tmp_path_factory):
    """{category: (seq_dir, gt_dir, meta, cfg)}: a full turn of a car in 8 frames (45 deg steps) and
    a partial turn (180-300 deg) of a chair in 6 frames, 60x80 pixels, seed 3, index 0."""
    root = tmp_path_factory.mktemp("turntable")
    cfgs = {
        "car": tiny_config(capture="turntable", n_frames=(8, 8)),
        "chair": tiny_config(capture="turntable", turntable_arc_deg=(180.0, 300.0)),
    }
    out = {}
    for cat, cfg in cfgs.items():
        s, g = root / cat / "sequences" / "seq000", root / cat / "ground_truth" / "seq000"
        meta = generate_sequence(cat, 0, s, g, cfg, seed=3)
        out[cat] = (s, g, meta, cfg)
    return out


def _mesh_scene(gt_dir) -> o3d.t.geometry.RaycastingScene:
    mesh = o3d.t.geometry.TriangleMesh.from_legacy(o3d.io.read_triangle_mesh(str(gt_dir / seqio.MESH)))
    sc = o3d.t.geometry.RaycastingScene(device=o3d.core.Device("CPU:0"))
    sc.add_triangles(mesh)
    return sc


def _cast(sc, origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Ray parameters (M,) at the first hit (inf = miss) of rays origins (M, 3) + t dirs (M, 3)."""
    rays = np.concatenate([origins, dirs], 1).astype(np.float32)
    return sc.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()


@pytest.mark.parametrize("cat", CATS)
def test_gt_poses_put_the_instance_on_the_rendered_mask(turntables, cat):
    """Every frame's GT pose (object frame) projects the visible GT points (points.ply) into the
    rendered object mask, and the mesh alone ray-cast from the GT pose gives the rendered mask and
    z-depth: a wrong sign of the turn in R_i, T_i would fail on every frame but the first."""
    _, gt, meta, cfg = turntables[cat]
    cams = seqio.read_cameras(gt / seqio.CAMERAS)
    fr = seqio.read_gt_frames(gt / seqio.FRAMES)
    pts = np.asarray(o3d.io.read_point_cloud(str(gt / seqio.POINTS)).points)
    sc = _mesh_scene(gt)
    H, W = cfg.height, cfg.width
    inside, near, ious, dz = [], [], [], []
    for i in range(meta["n_frames"]):
        K, R, T = cams["K"][i], cams["R"][i], cams["T"][i]
        C = camera_centre(R, T)
        # visible points: the ray from the camera centre to the point meets the mesh there first
        dist = np.linalg.norm(pts - C, axis=1)
        t_vis = _cast(sc, np.broadcast_to(C, pts.shape), (pts - C) / dist[:, None])
        vis = t_vis > dist - 1e-3 * meta["object_size"]
        Xc = transform_points(R, T, pts[vis])
        uv = np.rint(Xc[:, :2] / Xc[:, 2:] * np.diag(K)[:2] + K[:2, 2]).astype(int)
        ok = (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
        assert ok.sum() > 200  # the object is in view
        m = fr["mask"][i]
        inside.append(m[uv[ok, 1], uv[ok, 0]].mean())
        near.append(cv2.dilate(m.astype(np.uint8), np.ones((3, 3), np.uint8))[uv[ok, 1], uv[ok, 0]].mean())
        # the mesh on its own from the GT pose: z-depth (unit camera-z rays) and silhouette
        d = depth_to_points(np.ones((H, W)), K).reshape(-1, 3) @ R
        t = _cast(sc, np.broadcast_to(C, d.shape), d).reshape(H, W)
        hit = np.isfinite(t)
        ious.append((hit & m).sum() / (hit | m).sum())
        dz.append(np.abs(t[hit & m] - fr["depth"][i][hit & m]) / fr["depth"][i][hit & m])
    dz = np.concatenate(dz)
    # measured: 93-99% of the points on a mask pixel (the misses are silhouette points of a 60x80
    # image, as many as a walk-around's: chair legs are 1-2 pixels wide), 100% within one pixel;
    # IoU 1.0 and relative depth error 0 (median) / 3e-6 (max, float32 vertices). With the turn's
    # sign flipped the IoU drops to 0.35-0.95.
    assert min(inside) > 0.9 and np.mean(inside) > 0.93, inside
    assert min(near) > 0.999, near
    assert min(ious) > 0.99, ious
    assert np.median(dz) < 1e-6 and dz.max() < 1e-4


@pytest.mark.parametrize("cat", CATS)
def test_room_is_static_and_the_object_turns(turntables, cat):
    """Pixels of the room away from the object and its shadow are the same in two frames up to the
    rgb noise; object pixels change (shape, texture and shading all turn)."""
    seq, gt, meta, cfg = turntables[cat]
    fr = seqio.read_gt_frames(gt / seqio.FRAMES)
    tt = meta["turntable"]
    K = seqio.read_cameras(gt / seqio.CAMERAS)["K"][0]
    R_cam, T_cam = np.array(tt["camera_R"]), np.array(tt["camera_T"])
    a, b = 0, 2
    # room points seen by every pixel (the camera does not move): beyond the reach of the object's
    # shadow = its largest distance from the turn axis + its height / tan(sun elevation)
    Ri, Ti = invert_pose(R_cam, T_cam)
    P = transform_points(Ri, Ti, depth_to_points(fr["depth"][a].astype(np.float64), K))
    lo, hi = np.array(meta["bbox_min"]), np.array(meta["bbox_max"])
    sun = np.array(meta["scene"]["sun"])
    reach = np.linalg.norm(np.maximum(np.abs(lo[:2]), np.abs(hi[:2]))) + hi[2] / np.tan(np.arcsin(sun[2]))
    far = np.linalg.norm(P[..., :2] - np.array(tt["centre"])[:2], axis=-1) > reach
    room = ~fr["mask"][a] & ~fr["mask"][b] & far
    assert room.mean() > 0.25  # measured 0.33 (car), 0.38 (chair)
    np.testing.assert_allclose(fr["depth"][a][room], fr["depth"][b][room], rtol=1e-6)
    ia, ib = (seqio.read_rgb(seq / seqio.RGB_DIR / seqio.frame_name(k)).astype(float) for k in (a, b))
    diff = (ia - ib)[room]
    # noise only: two frames' independent noise, std sqrt(2) x 1.5 grey levels (measured 2.14-2.17)
    assert abs(diff.mean()) < 0.2 and diff.std() < 1.6 * cfg.rgb_noise_std
    # nearer the object the floor changes: its cast shadow turns with it (measured std 15-18)
    near = ~fr["mask"][a] & ~fr["mask"][b] & ~far
    assert (ia - ib)[near].std() > 3 * diff.std()
    obj = fr["mask"][a] & fr["mask"][b]
    assert obj.sum() > 200
    assert np.abs(ia - ib)[obj].mean() > 10 * cfg.rgb_noise_std  # measured 52 (car), 69 (chair) grey levels
    assert not np.array_equal(fr["mask"][a], fr["mask"][b])


@pytest.mark.parametrize("cat", CATS)
def test_relative_rotations_are_the_turn_steps(turntables, cat):
    """R_{i+1} R_i^T = R_cam Rz(step) R_cam^T: a rotation by the turn step about the camera-frame
    image of the room's z axis; the room pose in meta.json is the same for every frame."""
    _, gt, meta, _ = turntables[cat]
    cams = seqio.read_cameras(gt / seqio.CAMERAS)
    tt = meta["turntable"]
    theta = np.deg2rad(tt["turn_deg"])
    n, arc = meta["n_frames"], meta["path"]["arc_deg"]
    step = np.deg2rad(arc / (n if arc >= 360.0 - 1e-9 else n - 1))
    np.testing.assert_allclose(np.diff(theta), tt["turn_direction"] * step, atol=1e-12)
    assert theta[0] == 0.0
    R, T = cams["R"], cams["T"]
    R_cam, T_cam, c = np.array(tt["camera_R"]), np.array(tt["camera_T"]), np.array(tt["centre"])
    rel = R[1:] @ R[:-1].swapaxes(1, 2)
    np.testing.assert_allclose(geodesic_angle(rel), step, atol=1e-9)
    axis = np.broadcast_to(R_cam[:, 2], (n - 1, 3))  # room z in camera coordinates
    np.testing.assert_allclose(so3_log(rel), tt["turn_direction"] * step * axis, atol=1e-9)
    # back to the room: g_cam = g_i o M_i^-1 is the same fixed camera in every frame
    Rz = rot_z(theta)
    np.testing.assert_allclose(R @ Rz.swapaxes(1, 2), np.broadcast_to(R_cam, R.shape), atol=1e-12)
    np.testing.assert_allclose(T - (c - Rz @ c) @ R_cam.T, np.broadcast_to(T_cam, T.shape), atol=1e-12)
    # seen from the object, the camera circles it at a fixed height and distance (no tripod jitter)
    C = camera_centre(R, T)
    r_xy = meta["path"]["radius_mean"] * np.cos(np.deg2rad(meta["path"]["elevation_mean_deg"]))
    np.testing.assert_allclose(np.linalg.norm(C[:, :2] - c[:2], axis=1), r_xy, rtol=1e-9)
    np.testing.assert_allclose(C[:, 2], tt["camera_centre"][2], rtol=1e-12)
    assert json.loads((gt / seqio.META).read_text())["capture"] == "turntable"


def test_texture_turns_with_the_object():
    """With ambient light only and no noise the rendered colour is the albedo: it must equal the
    object texture at the hit points mapped back into the canonical frame by the GT pose (and not
    the texture at the room-frame points, which would make the pattern slide over the object)."""
    cfg = tiny_config(capture="turntable", ambient=1.0, rgb_noise_std=0.0, n_frames=(4, 4))
    inst = make_instance_for("car", "train", 2, 5)
    p = turntable(make_rng(5, "car", "train", 2, "path"), cfg, inst.centre, inst.size)
    sc = build_scene(inst, cfg, np.random.default_rng(0), p["radius_mean"], float(p["eye"][:, 2].max()))
    K = intrinsics_from_fov(cfg.width, cfg.height, cfg.fov_deg)
    tex = sc.surfaces[OBJECT_ID]
    i = 1  # a 90 deg turn
    sc.set_object_pose(p["object_R"][i], p["object_t"][i])
    out = sc.render(K, p["room_R"], p["room_T"], cfg.height, cfg.width)
    m = out["mask"]
    Ri, Ti = invert_pose(p["R"][i], p["T"][i])  # GT pose: camera to canonical
    Xcam = depth_to_points(out["depth"].astype(np.float64), K)[m]
    X = transform_points(Ri, Ti, Xcam)
    # the part of each pixel's triangle, found on the canonical mesh
    part = tex.triangle_part[_nearest_triangle(inst, X)]
    expected = np.clip(np.round(255 * tex.texture(X, part)), 0, 255)
    err = np.abs(out["rgb"][m] - expected)
    Xr = transform_points(*invert_pose(p["room_R"], p["room_T"]), Xcam)
    err_room = np.abs(out["rgb"][m] - np.clip(np.round(255 * tex.texture(Xr, part)), 0, 255))
    # measured: 0 at every one of the 1226 object pixels; the room-frame texture is off by 36 (median)
    assert np.median(err) == 0 and (err > 1).mean() < 0.01
    assert np.median(err_room) > 10


def _nearest_triangle(inst, X: np.ndarray) -> np.ndarray:
    """Index (M,) of the instance triangle closest to each canonical point X (M, 3)."""
    sc = o3d.t.geometry.RaycastingScene(device=o3d.core.Device("CPU:0"))
    sc.add_triangles(inst.tensor_mesh())
    return sc.compute_closest_points(o3d.core.Tensor(X.astype(np.float32)))["primitive_ids"].numpy()
