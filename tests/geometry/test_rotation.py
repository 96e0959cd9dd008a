import numpy as np
import pytest
import torch

from vpdr.geometry import geodesic_angle, random_rotation, rotation_6d_to_matrix, so3_exp, so3_log


def test_exp_log_round_trip_numpy_and_torch(rng):
    R = random_rotation(rng, 50)
    np.testing.assert_allclose(so3_exp(so3_log(R)), R, atol=1e-12)
    Rt = torch.from_numpy(R)
    torch.testing.assert_close(so3_exp(so3_log(Rt)), Rt, atol=1e-12, rtol=0)


def test_geodesic_angle_of_known_rotation():
    w = np.array([0.0, 0.0, np.deg2rad(30.0)])
    R = so3_exp(w)
    assert np.rad2deg(geodesic_angle(R)) == pytest.approx(30.0, abs=1e-10)
    # the paper's e_R = 2^-1/2 ||log R||_F, computed from the matrix log of the skew matrix
    W = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    assert np.linalg.norm(W) / np.sqrt(2) == pytest.approx(geodesic_angle(R), abs=1e-12)
    assert float(geodesic_angle(torch.from_numpy(R))) == pytest.approx(np.deg2rad(30.0), abs=1e-10)


@pytest.mark.parametrize("angle", [0.0, 1e-8, np.pi - 1e-6, np.pi])
def test_log_singular_cases(angle, rng):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    R = so3_exp(axis * angle)
    assert geodesic_angle(R) == pytest.approx(angle, abs=1e-6)
    np.testing.assert_allclose(so3_exp(so3_log(R)), R, atol=1e-6)


def test_6d_gives_rotations_and_is_identity_on_first_two_columns(rng):
    R = torch.from_numpy(random_rotation(rng, 8))
    x = torch.cat([R[..., :, 0], R[..., :, 1]], dim=-1)
    torch.testing.assert_close(rotation_6d_to_matrix(x), R, atol=1e-12, rtol=0)
    y = torch.randn(4, 6, dtype=torch.float64)
    M = rotation_6d_to_matrix(y)
    torch.testing.assert_close(M @ M.transpose(-1, -2), torch.eye(3, dtype=torch.float64).expand(4, 3, 3))
    assert torch.allclose(torch.linalg.det(M), torch.ones(4, dtype=torch.float64))


def test_random_rotation_max_angle(rng):
    R = random_rotation(rng, 100, max_angle=0.1)
    assert geodesic_angle(R).max() <= 0.1 + 1e-12


def test_shape_errors_are_named():
    with pytest.raises(ValueError, match=r"R: expected shape \(\.\.\., 3, 3\)"):
        so3_log(np.zeros((3, 4)))
