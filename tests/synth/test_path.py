"""Walk-around camera paths: coverage, step sizes, start azimuths, jitter, sensor holes."""

from __future__ import annotations

import numpy as np

from vpdr.geometry import camera_centre, geodesic_angle, project, transform_points
from vpdr.synth import SynthConfig
from vpdr.synth.generate import intrinsics_from_fov, make_instance_for, make_rng
from vpdr.synth.path import smooth_noise, walkaround
from vpdr.synth.sensor import sensor_depth


def test_paths_circle_the_object_with_small_steps():
    cfg = SynthConfig()
    starts = []
    for idx in range(6):
        inst = make_instance_for("chair", "train", idx, 0)
        p = walkaround(make_rng(0, "chair", "train", idx, "path"), cfg, inst.centre, inst.size)
        n = p["n_frames"]
        assert n >= cfg.n_frames[0]
        az = np.unwrap(np.deg2rad(p["azimuth_deg"]))
        steps = np.rad2deg(np.abs(np.diff(az)))
        assert steps.max() <= cfg.max_step_deg + 1e-9
        assert np.rad2deg(abs(az[-1] - az[0])) + steps[0] >= cfg.arc_deg[0] - 1e-6
        C = camera_centre(p["R"], p["T"])
        assert C[:, 2].min() > 0  # above the floor
        d = np.linalg.norm(C - inst.centre, axis=1) / inst.size
        assert cfg.radius[0] * 0.8 < d.min() and d.max() < cfg.radius[1] * 1.2
        # the object centre stays near the image centre (look-at with small target jitter)
        K = intrinsics_from_fov(cfg.width, cfg.height, cfg.fov_deg)
        uv, z = project(K, transform_points(p["R"], p["T"], np.broadcast_to(inst.centre, (n, 1, 3))))
        assert np.all(z > 0) and np.abs(uv[:, 0] - K[:2, 2]).max() < 0.25 * cfg.width
        # hand-held: rotation steps are smooth (no frame much jumpier than the path's mean step)
        rs = np.rad2deg(geodesic_angle(p["R"][1:] @ p["R"][:-1].swapaxes(1, 2)))
        assert rs.max() < 2.0 * np.median(rs)
        starts.append(p["start_azimuth_deg"])
    assert np.ptp(starts) > 90  # every sequence starts from its own side


def test_smooth_noise_has_unit_variance():
    w = smooth_noise(np.random.default_rng(0), (20000, 3), 3.0, "wrap")
    assert abs(w.std() - 1.0) < 0.05
    assert np.corrcoef(w[1:, 0], w[:-1, 0])[0, 1] > 0.8  # neighbouring frames move together


def test_sensor_holes_and_noise_follow_the_model():
    cfg = SynthConfig(depth_dropout=0.0)
    rng = np.random.default_rng(0)
    D = np.full((100, 100), 2.0, np.float32)
    D[:, 50:] = 3.0  # a depth edge
    D[:10] = 9.0  # beyond the range
    cos = np.ones_like(D)
    cos[90:] = 0.05  # grazing
    out = sensor_depth(D, cos, rng, cfg)
    assert np.all(out[:10] == 0) and np.all(out[90:] == 0)
    assert np.all(out[10:90, 48:52] == 0)  # the discontinuity, dilated
    a, b, z0 = cfg.depth_noise
    flat = out[12:88, :45]
    assert np.all(flat > 0)
    sigma = a + b * (2.0 - z0) ** 2
    q = 2.0**2 / cfg.depth_disparity_bf * cfg.depth_disparity_step  # disparity step at 2 m (metres)
    expected = np.sqrt(sigma**2 + q**2 / 12)
    assert abs((flat - 2.0).std() - expected) < 0.25 * expected
    # random dropouts at about the configured rate
    out2 = sensor_depth(
        np.full((200, 200), 1.5, np.float32), np.ones((200, 200)), rng, SynthConfig(depth_dropout=0.02)
    )
    assert 0.01 < (out2 == 0).mean() < 0.04
