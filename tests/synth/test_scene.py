"""The renderer: pixel-centre convention, z-depth, visibility of mesh points, SIFT texture."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from vpdr.geometry import intrinsics_matrix, look_at
from vpdr.synth import SynthConfig
from vpdr.synth.generate import intrinsics_from_fov, make_instance_for
from vpdr.synth.path import walkaround
from vpdr.synth.scene import build_scene
from vpdr.synth.shapes import sample_surface_points


def _scene(cat="car", **kw):
    cfg = SynthConfig(**kw)
    inst = make_instance_for(cat, "train", 5, 1)
    return cfg, inst, build_scene(inst, cfg, np.random.default_rng(0), 1.2 * inst.size, 2.0)


def test_floor_depth_is_z_depth_at_integer_pixel_centres():
    _, inst, sc = _scene(n_clutter=0)
    H, W = 61, 81
    K = intrinsics_matrix(70.0, 72.0, 40.3, 29.6)
    # looking down at the floor away from the object, inside the room whatever its yaw
    eye = np.array([5.0, 1.5, 2.5])
    R, T = look_at(eye, np.array([8.0, 4.5, 0.0]))
    out = sc.render(K, R, T, H, W)
    floor = out["geometry"] == 1
    assert floor.mean() > 0.5
    v, u = np.nonzero(floor)
    d = (np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u, float)], 1)) @ R
    z_expected = -eye[2] / d[:, 2]  # ray parameter at z = 0 with unit camera-z direction = z-depth
    np.testing.assert_allclose(out["depth"][floor], z_expected, rtol=2e-6)
    # a half-pixel shift would be ~100x larger than the tolerance
    dz = np.abs(np.diff(out["depth"], axis=0))[floor[1:] & floor[:-1]]
    assert np.median(dz) / np.median(out["depth"][floor]) > 1e-3


def test_surface_points_project_to_the_pixel_that_renders_them():
    """Look at surface points from outside: each lands on the (integer) principal point, where
    the rendered z-depth equals its distance and the mask is set."""
    for cat in ("car", "chair"):
        _, inst, sc = _scene(cat, n_clutter=0)
        rng = np.random.default_rng(1)
        pts, nrm = sample_surface_points(inst, 40, rng)
        H, W = 41, 61
        K = intrinsics_matrix(50.0, 50.0, 30.0, 20.0)  # integer principal point
        good = tried = 0
        for X, n in zip(pts, nrm, strict=True):
            up = np.array([0.0, 0.0, 1.0])
            view = n + 0.5 * up if abs(n[2]) < 0.9 else n + 0.5 * np.array([1.0, 0.3, 0.0])
            eye = X + 1.3 * inst.size * view / np.linalg.norm(view)
            if eye[2] < 0.05:  # e.g. a car's underside: only visible from below the floor
                continue
            tried += 1
            R, T = look_at(eye, X)
            out = sc.render(K, R, T, H, W)
            z = np.linalg.norm(eye - X)
            dz = out["depth"][20, 30] - z
            seen = abs(dz) < 1e-4 * z and out["mask"][20, 30]
            good += seen
            # otherwise something else is in front (a chair's other legs), never a near miss
            assert seen or dz < -0.01 * inst.size, f"{cat}: depth off by {dz:.5f} m at {X}"
        assert tried >= 20
        assert good >= 0.6 * tried, f"{cat}: {good} of {tried} surface points seen where expected"


def test_frames_have_many_sift_keypoints_on_object_and_background():
    for cat in ("car", "chair"):
        cfg = SynthConfig()
        inst = make_instance_for(cat, "train", 0, 0)
        path = walkaround(np.random.default_rng(2), cfg, inst.centre, inst.size)
        sc = build_scene(
            inst, cfg, np.random.default_rng(3), path["radius_mean"], float(path["eye"][:, 2].max())
        )
        K = intrinsics_from_fov(cfg.width, cfg.height, cfg.fov_deg)
        out = sc.render(K, path["R"][0], path["T"][0], cfg.height, cfg.width, np.random.default_rng(0), 1.5)
        kp = cv2.SIFT_create().detect(cv2.cvtColor(out["rgb"], cv2.COLOR_RGB2GRAY), None)
        on = sum(bool(out["mask"][round(k.pt[1]), round(k.pt[0])]) for k in kp)
        assert len(kp) > 500, cat
        assert on > 100, f"{cat}: only {on} keypoints on the object"


def test_render_rejects_bad_shapes():
    _, _, sc = _scene(n_clutter=0)
    import pytest

    with pytest.raises(ValueError, match="K, R, T"):
        sc.render(np.eye(3), np.eye(3), np.zeros(4), 10, 10)


def test_room_walls_are_not_aligned_with_the_object_frame():
    # An axis-aligned room gives every sequence the camera azimuth in the object's canonical frame
    # (mod 90 deg): the walls' yaw must vary from scene to scene, and the geometry must follow it.
    cfg = SynthConfig(n_clutter=0)
    inst = make_instance_for("car", "train", 5, 1)
    yaws = []
    for seed in range(12):
        sc = build_scene(inst, cfg, np.random.default_rng(seed), 1.2 * inst.size, 2.0)
        yaws.append(sc.info["room_yaw_deg"])
        # a ray along the room's own x axis from the object meets the wall at floor_half_size
        a = np.deg2rad(sc.info["room_yaw_deg"])
        K = intrinsics_matrix(50.0, 50.0, 40.0, 30.0)
        eye = np.array([0.0, 0.0, 1.0]) + 0.6 * inst.size * np.array([np.cos(a), np.sin(a), 0.0])
        R, T = look_at(eye, eye + np.array([np.cos(a), np.sin(a), 0.0]))
        out = sc.render(K, R, T, 61, 81)
        expected = sc.info["floor_half_size"] - 0.6 * inst.size
        assert out["depth"][30, 40] == pytest.approx(expected, rel=1e-4)
    phase = np.sort(np.mod(yaws, 90.0))
    assert phase[-1] - phase[0] > 45.0


def _off_hue_fraction(rgb: np.ndarray, mask: np.ndarray) -> float:
    """Share of the object's saturated pixels whose hue is > 0.2 turns from the object's mean hue."""
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV_FULL).astype(float)
    m = mask & (hsv[..., 1] > 90)
    h = hsv[..., 0][m] / 256.0
    mean = np.angle(np.mean(np.exp(2j * np.pi * h))) / (2 * np.pi)
    return float((np.abs((h - mean + 0.5) % 1.0 - 0.5) > 0.2).mean())


def test_object_texture_scales_repaint_the_object_alone():
    """``object_texture_scales`` [0.1, 0.1, 40] smooths away the body's contrasting blobs
    (instance-unique marks) and keeps its speckles; the room is rendered as before."""
    K = intrinsics_matrix(200.0, 200.0, 60.0, 45.0)
    off = {"default": [], "plain": []}
    for idx in range(5):
        views = {}
        for name, scales in (("default", None), ("plain", (0.1, 0.1, 40.0))):
            cfg = SynthConfig(n_clutter=0, ambient=1.0, shadows=False, object_texture_scales=scales)
            inst = make_instance_for("car", "train", idx, 1)
            sc = build_scene(inst, cfg, np.random.default_rng(0), 1.2 * inst.size, 2.0)
            R, T = look_at(np.array([1.4, -1.1, 0.9]) * inst.size, np.array([0.0, 0.0, 0.25 * inst.size]))
            views[name] = sc.render(K, R, T, 91, 121)
            off[name].append(_off_hue_fraction(views[name]["rgb"], views[name]["mask"]))
        obj = views["default"]["mask"]
        assert obj.mean() > 0.15
        np.testing.assert_array_equal(views["plain"]["mask"], obj)
        np.testing.assert_array_equal(views["plain"]["rgb"][~obj], views["default"]["rgb"][~obj])
        # the fine speckles stay: the body still varies from pixel to pixel
        inner = cv2.erode(obj.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
        fine = {k: np.abs(np.diff(v["rgb"].astype(np.float32), axis=1))[inner[:, 1:] & inner[:, :-1]].mean()
                for k, v in views.items()}
        assert fine["plain"] > 0.5 * fine["default"], fine
    # measured: default 0.15-0.32 of the body off its hue (blobs), plain 0 on 4 of 5 (one two-tone car)
    assert np.median(off["plain"]) < 0.05 and np.median(off["plain"]) < np.median(off["default"]) / 3, off


def test_object_texture_scales_are_checked():
    with pytest.raises(ValueError, match="synth.object_texture_scales"):
        SynthConfig(object_texture_scales=(1.0, 2.0))
