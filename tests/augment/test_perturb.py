"""Random camera perturbations: conventions, ranges, forward bias, determinism, config checks."""

from __future__ import annotations

import math

import pytest
import torch

from vpdr.augment import AugmentConfig, sample_perturbation, scene_centre_depth
from vpdr.geometry import geodesic_angle

NONE = dict(rotation_deg=0.0, orbit_deg=0.0, translation=0.0, forward_bias=0.0)


def draw(cfg, B=2000, d=2.0, seed=0):
    g = torch.Generator().manual_seed(seed)
    return sample_perturbation(B, torch.full((B,), d, dtype=torch.float64), cfg, g)


def camera_centre_in_old_frame(dR, dT):
    return -(dR.transpose(-1, -2) @ dT[..., None])[..., 0]


def test_zero_ranges_give_the_identity():
    dR, dT = draw(AugmentConfig(**NONE), B=5)
    assert torch.equal(dR, torch.eye(3, dtype=dR.dtype).expand(5, 3, 3))
    assert torch.equal(dT, torch.zeros(5, 3, dtype=dT.dtype))


def test_rotation_about_the_camera_centre_keeps_the_centre():
    dR, dT = draw(AugmentConfig(**{**NONE, "rotation_deg": 7.0}))
    ang = torch.rad2deg(geodesic_angle(dR))
    assert float(ang.max()) <= 7.0 + 1e-9
    assert float(ang.max()) > 6.5  # the range is used, not just its start
    assert float(dT.abs().max()) < 1e-12


def test_orbit_keeps_the_scene_centre_fixed_and_the_distance():
    d = 3.0
    dR, dT = draw(AugmentConfig(**{**NONE, "orbit_deg": 20.0}), d=d)
    c = torch.tensor([0.0, 0.0, d], dtype=torch.float64)
    assert torch.allclose(dR @ c + dT, c.expand_as(dT), atol=1e-12)  # the centre does not move
    C = camera_centre_in_old_frame(dR, dT)
    assert torch.allclose((C - c).norm(dim=-1), torch.full((len(C),), d, dtype=C.dtype), atol=1e-12)
    assert float(torch.rad2deg(geodesic_angle(dR)).max()) <= 20.0 + 1e-9


def test_forward_bias_moves_the_camera_towards_the_scene():
    d, fb, t = 2.0, 0.12, 0.05
    dR, dT = draw(AugmentConfig(**{**NONE, "translation": t, "forward_bias": fb}), d=d)
    assert torch.equal(dR, torch.eye(3, dtype=dR.dtype).expand_as(dR))
    C = camera_centre_in_old_frame(dR, dT)  # = the camera motion m
    assert torch.allclose(C, -dT)
    # m_z = d (fb + U[-t, t]): mean d fb (standard error d t / sqrt(3 * 2000) = 0.0013)
    assert abs(float(C[:, 2].mean()) - d * fb) < 0.005
    assert float(C[:, 2].min()) >= d * (fb - t) - 1e-12 and float(C[:, 2].max()) <= d * (fb + t) + 1e-12
    assert float(C[:, :2].abs().max()) <= d * t + 1e-12
    assert bool((dT[:, 2] < 0).all())  # new-frame convention: points get closer


def test_default_config_dT_z_mostly_negative():
    dR, dT = draw(AugmentConfig())
    assert float((dT[:, 2] < 0).double().mean()) > 0.9


def test_translation_scales_with_the_scene_depth_and_draws_are_seeded():
    cfg = AugmentConfig()
    dR1, dT1 = draw(cfg, B=50, d=1.0, seed=3)
    dR7, dT7 = draw(cfg, B=50, d=7.0, seed=3)
    assert torch.allclose(dR1, dR7, atol=1e-12)
    assert torch.allclose(dT7, 7.0 * dT1, atol=1e-12)
    dR3, _ = draw(cfg, B=50, d=1.0, seed=4)
    assert not torch.allclose(dR1, dR3)


def test_float32_and_device_follow_depth_centre():
    g = torch.Generator().manual_seed(0)
    dR, dT = sample_perturbation(4, torch.ones(4), AugmentConfig(), g)
    assert dR.dtype == torch.float32 and dT.shape == (4, 3)
    assert torch.allclose(dR @ dR.transpose(-1, -2), torch.eye(3).expand(4, 3, 3), atol=1e-6)


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match="depth_centre"):
        sample_perturbation(3, torch.ones(4), AugmentConfig())
    with pytest.raises(ValueError, match="depth_centre"):
        sample_perturbation(2, torch.tensor([1.0, -1.0]), AugmentConfig())


@pytest.mark.parametrize("kw, field", [
    ({"probability": 1.5}, "probability"), ({"splat": "cubic"}, "splat"), ({"colour": "x"}, "colour"),
    ({"forward_bias": 0.8, "translation": 0.2}, "forward_bias"), ({"depth_source": "kinect"}, "depth_source"),
    ({"crack_min_neighbours": 9}, "crack_min_neighbours"), ({"min_weight": 1.0}, "min_weight"),
])
def test_config_errors_name_the_field(kw, field):
    with pytest.raises(ValueError, match=f"augment.{field}"):
        AugmentConfig(**kw)


def test_scene_centre_depth():
    D = torch.full((3, 8, 10), 5.0)
    D[0, 2:6, 2:8] = torch.arange(24, dtype=torch.float32).reshape(4, 6) + 1.0  # the centre window
    D[1] = 0.0
    D[1, 0, 0] = 4.0  # only a corner is valid: whole-image fallback
    D[2] = 0.0  # nothing valid: the default
    dc = scene_centre_depth(D, window=0.5, default=1.5)
    assert dc[0] == torch.arange(1.0, 25.0).median()  # (lower) median of the window only
    assert dc[1] == 4.0 and dc[2] == 1.5
    assert math.isfinite(float(scene_centre_depth(D[:1], valid=D[:1] > 10).item()))
