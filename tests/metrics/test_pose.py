import numpy as np
import pytest

from vpdr.geometry import compose_poses, random_rotation, so3_exp
from vpdr.metrics import (
    absolute_pose_errors,
    adjust_poses,
    average_precision,
    fit_global_similarity,
    relative_pose_errors,
)
from vpdr.metrics.pose import median_camera_distance


def random_cameras(rng, n):
    return random_rotation(rng, n), rng.normal(size=(n, 3)) + [0, 0, 5]


def test_e_R_of_a_known_30_degree_rotation(rng):
    R, T = random_cameras(rng, 5)
    Rp = so3_exp(np.array([0.0, np.deg2rad(30.0), 0.0])) @ R
    tg = fit_global_similarity(R, T, R, T)
    e_R, _ = absolute_pose_errors(R, T, Rp, T, tg)
    np.testing.assert_allclose(e_R, 30.0, atol=1e-9)


def test_global_similarity_recovers_a_random_similarity(rng):
    """Predictions in another frame and scale (g h, scaled) are adjusted back exactly."""
    R, T = random_cameras(rng, 20)
    Rh, Th, s = random_rotation(rng), rng.normal(size=3), 3.3
    Rp, Tp = compose_poses(R, T, Rh, Th)
    Tp = Tp / s
    tg = fit_global_similarity(R, T, Rp, Tp)
    assert tg.s_G == pytest.approx(s, rel=1e-6)
    Ra, Ta = adjust_poses(Rp, Tp, tg)
    np.testing.assert_allclose(Ra, R, atol=1e-6)
    np.testing.assert_allclose(Ta, T, atol=1e-6)
    e_R, e_C = absolute_pose_errors(R, T, Rp, Tp, tg)
    assert e_R.max() < 1e-6 and e_C.max() < 1e-6


def test_relative_errors_ignore_global_frame_and_scale(rng):
    R, T = random_cameras(rng, 10)
    Rh, Th = random_rotation(rng), rng.normal(size=3)
    Rp, Tp = compose_poses(R, T, Rh, Th)
    e_R, e_T = relative_pose_errors(R, T, Rp, 0.2 * Tp)
    assert len(e_R) == 45
    assert e_R.max() < 1e-6 and e_T.max() < 1e-6
    # a 10-degree error on one camera shows up in its 9 pairs only
    Rp[3] = so3_exp(np.array([np.deg2rad(10.0), 0, 0])) @ Rp[3]
    e_R, _ = relative_pose_errors(R, T, Rp, Tp)
    assert (np.abs(e_R - 10.0) < 1e-6).sum() == 9


def test_average_precision_perfect_and_reversed():
    acc = np.array([1, 1, 0, 0, 0], bool)
    assert average_precision([0.9, 0.8, 0.3, 0.2, 0.1], acc) == pytest.approx(1.0)
    # reversed ranking: positives at ranks 4 and 5 -> AP = (1/4 + 2/5) / 2
    assert average_precision([0.1, 0.2, 0.3, 0.8, 0.9], acc) == pytest.approx((0.25 + 0.4) / 2)
    assert average_precision([0.5, 0.4], [False, False]) == 0.0


def test_median_camera_distance_is_the_distance_of_the_camera_centres_from_the_origin(rng):
    """Cameras at distances 1..5 from the origin, in any orientation: T = -R C, so |T| is the
    distance whatever R; the median is 3, in the poses' own units."""
    R = random_rotation(rng, 5)
    C = rng.normal(size=(5, 3))
    C *= (np.arange(1.0, 6.0) / np.linalg.norm(C, axis=1))[:, None]
    T = -np.einsum("nij,nj->ni", R, C)
    assert median_camera_distance(R, T) == pytest.approx(3.0, rel=1e-12)
    assert median_camera_distance(R, 2.0 * T) == pytest.approx(6.0, rel=1e-12)
