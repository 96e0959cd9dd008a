"""PyTorch3D / CO3D NDC cameras and Pascal3D+ boxes and azimuths in the project's convention.

(The Pascal3D+ viewpoint conversion is checked against the toolbox's projection in
tests/testsets/test_pascal3d.py.)"""

from __future__ import annotations

import numpy as np
import pytest

from vpdr.geometry import intrinsics_matrix, project, random_rotation, transform_points
from vpdr.geometry.benchmark_cameras import (
    box_edges_to_matlab,
    box_matlab_to_edges,
    opencv_to_pytorch3d_ndc,
    pascal3d_azimuth,
    pytorch3d_ndc_to_opencv,
)


def _pytorch3d_pixels(X, R, T, focal, principal, hw, fmt):
    """PyTorch3D's projection as its docs define it: view coordinates ``X @ R + T`` (x left, y up),
    NDC ``f * x / z + p``, and pixel ``i``'s centre at NDC ``1 - (2 i + 1) / W`` along the shorter
    side (isotropic; each side with ndc_norm_image_bounds), +x left and +y up."""
    Xv = X @ R + T
    ndc = focal * Xv[:, :2] / Xv[:, 2:3] + principal
    H, W = hw
    s = np.full(2, min(H, W) / 2.0) if fmt == "ndc_isotropic" else np.array([W / 2.0, H / 2.0])
    return np.array([W / 2.0, H / 2.0]) - ndc * s - 0.5


@pytest.mark.parametrize("fmt", ["ndc_isotropic", "ndc_norm_image_bounds"])
@pytest.mark.parametrize("hw", [(480, 640), (900, 600)])
def test_pytorch3d_ndc_camera_projects_like_pytorch3d(fmt, hw):
    rng = np.random.default_rng(1)
    R = random_rotation(rng)
    T = np.array([0.1, -0.2, 4.0])
    K = intrinsics_matrix(700.0, 690.0, hw[1] / 2 + 13.2, hw[0] / 2 - 7.9)
    X = rng.normal(0.0, 0.5, (40, 3)) @ R  # points around the origin, in front of the camera
    Rp, Tp, f, p = opencv_to_pytorch3d_ndc(K, R, T, hw, fmt)
    uv, z = project(K, transform_points(R, T, X))
    assert (z > 0).all()
    np.testing.assert_allclose(_pytorch3d_pixels(X, Rp, Tp, f, p, hw, fmt), uv, atol=1e-9)
    K2, R2, T2 = pytorch3d_ndc_to_opencv(Rp, Tp, f, p, hw, fmt)
    for a, b in ((K2, K), (R2, R), (T2, T)):
        np.testing.assert_allclose(a, b, atol=1e-12)


def test_pytorch3d_principal_point_zero_is_the_image_centre():
    K, _, _ = pytorch3d_ndc_to_opencv(np.eye(3), np.zeros(3), [2.0, 2.0], [0.0, 0.0], (100, 200), "ndc_isotropic")
    np.testing.assert_allclose(K, intrinsics_matrix(100.0, 100.0, 99.5, 49.5))  # OpenCV centres: (W - 1) / 2
    with pytest.raises(ValueError, match="intrinsics_format"):
        pytorch3d_ndc_to_opencv(np.eye(3), np.zeros(3), [2.0, 2.0], [0.0, 0.0], (100, 200), "screen")


def test_voc_box_round_trip_and_whole_image():
    np.testing.assert_allclose(box_matlab_to_edges([1, 1, 640, 480]), [-0.5, -0.5, 639.5, 479.5])
    b = np.array([12.0, 30.0, 250.0, 199.0])
    np.testing.assert_allclose(box_edges_to_matlab(box_matlab_to_edges(b)), b)


def test_azimuth_of_cameras_around_the_z_axis():
    # a camera at azimuth a (Pascal3D+: C = (sin a, -cos a, .)) looking at the origin
    for a in (0.0, 45.0, 179.0, 270.0, 359.0):
        r = np.deg2rad(a)
        C = 5.0 * np.array([np.sin(r), -np.cos(r), 0.5])
        z = -C / np.linalg.norm(C)
        x = np.cross(z, [0.0, 0.0, 1.0])
        x /= np.linalg.norm(x)
        R = np.stack([x, np.cross(z, x), z])
        assert np.linalg.det(R) == pytest.approx(1.0)
        assert float(pascal3d_azimuth(R)) == pytest.approx(a, abs=1e-9)
