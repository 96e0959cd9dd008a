import numpy as np
import pytest

from vpdr.geometry import (
    colmap_to_opencv_intrinsics,
    crop_intrinsics,
    depth_to_points,
    intrinsics_matrix,
    opencv_to_colmap_intrinsics,
    project,
    scale_intrinsics,
)


def test_project_unproject_round_trip(rng):
    K = intrinsics_matrix(200.0, 210.0, 31.5, 23.5)
    D = rng.uniform(1.0, 5.0, size=(48, 64))
    P = depth_to_points(D, K)
    uv, z = project(K, P.reshape(-1, 3))
    v, u = np.mgrid[0:48, 0:64]
    np.testing.assert_allclose(uv[:, 0], u.ravel(), atol=1e-9)
    np.testing.assert_allclose(uv[:, 1], v.ravel(), atol=1e-9)
    np.testing.assert_allclose(z, D.ravel(), atol=1e-12)


def test_scale_intrinsics_keeps_pixel_edges():
    K = intrinsics_matrix(100.0, 100.0, 159.5, 119.5)  # centred in a 320x240 image
    K2 = scale_intrinsics(K, 0.5, 0.5)  # 160x120
    assert K2[0, 2] == pytest.approx(79.5) and K2[1, 2] == pytest.approx(59.5)
    assert K2[0, 0] == pytest.approx(50.0)


def test_crop_and_colmap_offsets():
    K = intrinsics_matrix(100.0, 100.0, 50.0, 40.0)
    assert crop_intrinsics(K, 10, 5)[0, 2] == 40.0
    Kc = opencv_to_colmap_intrinsics(K)
    assert Kc[0, 2] == 50.5
    np.testing.assert_array_equal(colmap_to_opencv_intrinsics(Kc), K)
