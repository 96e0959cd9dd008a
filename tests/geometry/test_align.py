import numpy as np
import pytest

from vpdr.geometry import align_poses_sim3, compose_poses, geodesic_angle, random_rotation, umeyama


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
