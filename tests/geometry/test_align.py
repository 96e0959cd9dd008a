import numpy as np
import pytest

from vpdr.geometry import (
    align_poses_axes,
    align_poses_sim3,
    camera_centre,
    compose_poses,
    geodesic_angle,
    look_at,
    random_rotation,
    umeyama,
)


def test_umeyama_recovers_random_similarity(rng):
    src = rng.normal(size=(30, 3))
    s, R, t = 2.7, random_rotation(rng), rng.normal(size=3)
    dst = s * src @ R.T + t
    s2, R2, t2 = umeyama(src, dst)
    assert s2 == pytest.approx(s, rel=1e-6)
    np.testing.assert_allclose(R2, R, atol=1e-6)
    np.testing.assert_allclose(t2, t, atol=1e-6)


def test_umeyama_rigid_and_reflection_safe(rng):
    src = rng.normal(size=(10, 3))
    R = random_rotation(rng)
    s, R2, _ = umeyama(src, src @ R.T, with_scale=False)
    assert s == 1.0
    assert np.linalg.det(R2) == pytest.approx(1.0)


def test_align_poses_sim3_undoes_a_gauge(rng):
    """Cameras in an arbitrary SfM gauge (g h, scaled by lam) align back to the reference."""
    n = 12
    R, T = random_rotation(rng, n), rng.normal(size=(n, 3))
    Rh, Th, lam = random_rotation(rng), rng.normal(size=3), 0.37
    Rg, Tg = compose_poses(R, T, Rh, Th)
    out = align_poses_sim3(Rg, lam * Tg, R, T, with_scale=True)
    assert geodesic_angle(out["R"], R).max() < 1e-9
    np.testing.assert_allclose(out["T"], T, atol=1e-9)
    assert out["s"] == pytest.approx(1 / lam)


def test_align_poses_axes_undoes_a_gauge_and_pins_the_rotation_about_a_straight_path(rng):
    """Cameras on a straight line with noisy centres: the centres-only fit cannot tell the rotation
    about the line (its errors leak into e_R); the centres + axis-points fit keeps e_R at the noise."""
    n = 20
    eye = np.stack([np.linspace(-1, 1, n), np.full(n, -3.0), np.full(n, 0.5)], 1)
    R, T = look_at(eye, np.zeros((n, 3)))
    Rh, Th, lam = random_rotation(rng), rng.normal(size=3), 0.37
    Rg, Tg = compose_poses(R, T, Rh, Th)  # the same cameras in another gauge
    exact = align_poses_axes(Rg, lam * Tg, R, T, with_scale=True)
    assert geodesic_angle(exact["R"], R).max() < 1e-9 and exact["s"] == pytest.approx(1 / lam)
    np.testing.assert_allclose(exact["T"], T, atol=1e-9)
    # centre noise of 1% of the path length, exact rotations
    C = camera_centre(Rg, lam * Tg) + 0.01 * lam * rng.normal(size=(n, 3))
    Tn = -np.einsum("nij,nj->ni", Rg, C)
    e_centres = np.degrees(geodesic_angle(align_poses_sim3(Rg, Tn, R, T)["R"], R))
    e_axes = np.degrees(geodesic_angle(align_poses_axes(Rg, Tn, R, T)["R"], R))
    # measured: 0.43 deg with the axes, 34 deg on centres only (rng seed of conftest)
    assert np.median(e_axes) < 1.0 and np.median(e_centres) > 10 * np.median(e_axes)
    # axis_length 0 is the centres-only fit
    zero = align_poses_axes(Rg, Tn, R, T, axis_length=0)
    np.testing.assert_allclose(zero["R"], align_poses_sim3(Rg, Tn, R, T)["R"])
    # an axis length in the estimate's units (e.g. SfM depth) is the same fit as in the reference's
    est = align_poses_axes(Rg, Tn, R, T, est_axis_length=2.0 * lam)
    s0 = align_poses_sim3(Rg, Tn, R, T)["s"]  # converted with the centres-only fit's scale
    ref = align_poses_axes(Rg, Tn, R, T, axis_length=2.0 * lam * s0)
    assert est["axis_length"] == pytest.approx(ref["axis_length"])
    np.testing.assert_allclose(est["R"], ref["R"], atol=1e-12)
