"""Round trips and fixed cases of the pose-convention conversions."""

import numpy as np
import pytest

from vpdr.geometry import (
    c2w_to_w2c,
    camera_centre,
    colmap_qvec_to_rotation,
    look_at,
    middlebury_par_to_w2c,
    opengl_c2w_to_w2c,
    random_rotation,
    rotation_to_colmap_qvec,
    w2c_to_c2w,
    w2c_to_middlebury_par,
    w2c_to_opengl_c2w,
)


@pytest.fixture
def poses(rng):
    return random_rotation(rng, 5), rng.normal(size=(5, 3))


def test_c2w_round_trip(poses):
    R, T = poses
    M = w2c_to_c2w(R, T)
    assert M.shape == (5, 4, 4)
    np.testing.assert_allclose(M[:, 3], [[0, 0, 0, 1]] * 5)
    # camera-to-world translation column is the camera centre
    np.testing.assert_allclose(M[:, :3, 3], camera_centre(R, T), atol=1e-12)
    R2, T2 = c2w_to_w2c(M)
    np.testing.assert_allclose(R2, R, atol=1e-12)
    np.testing.assert_allclose(T2, T, atol=1e-12)
    # a 3x4 matrix is accepted too
    R3, T3 = c2w_to_w2c(M[:, :3])
    np.testing.assert_allclose(T3, T, atol=1e-12)


def test_c2w_maps_camera_points_to_world(poses):
    R, T = poses
    M = w2c_to_c2w(R, T)
    X = np.array([0.3, -0.2, 2.0])
    p_cam = R[0] @ X + T[0]
    np.testing.assert_allclose(M[0, :3, :3] @ p_cam + M[0, :3, 3], X, atol=1e-12)


def test_opengl_round_trip_and_axes():
    # camera at (0, 0, 5) looking at the origin, world up +y
    R, T = look_at(np.array([0.0, 0.0, 5.0]), np.zeros(3), up=(0.0, 1.0, 0.0))
    M = w2c_to_opengl_c2w(R, T)
    # OpenGL: the camera looks down its -z axis, so the third column points from the target to the eye
    np.testing.assert_allclose(M[:3, 2], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(M[:3, 1], [0, 1, 0], atol=1e-12)  # y up
    np.testing.assert_allclose(M[:3, 3], [0, 0, 5], atol=1e-12)
    R2, T2 = opengl_c2w_to_w2c(M)
    np.testing.assert_allclose(R2, R, atol=1e-12)
    np.testing.assert_allclose(T2, T, atol=1e-12)


def test_opengl_batch_round_trip(poses):
    R, T = poses
    R2, T2 = opengl_c2w_to_w2c(w2c_to_opengl_c2w(R, T))
    np.testing.assert_allclose(R2, R, atol=1e-12)
    np.testing.assert_allclose(T2, T, atol=1e-12)


def test_middlebury_par_round_trip(poses):
    R, T = poses
    K = np.array([[1520.4, 0, 302.32], [0, 1525.9, 246.87], [0, 0, 1]])
    v = w2c_to_middlebury_par(K, R, T)
    assert v.shape == (5, 21)
    K2, R2, T2 = middlebury_par_to_w2c(v)
    np.testing.assert_allclose(K2, np.broadcast_to(K, (5, 3, 3)))
    np.testing.assert_allclose(R2, R)
    np.testing.assert_allclose(T2, T)


def test_middlebury_par_projects_like_P():
    # the first line of templeSR_par.txt: the temple's bounding box centre projects inside the image
    line = (
        "1520.400000 0.000000 302.320000 0.000000 1525.900000 246.870000 0.000000 0.000000 1.000000 "
        "0.02187598221295043000 0.98329680886213122000 -0.18068986436368856000 0.99856708067455469000 "
        "-0.01266114646423925600 0.05199500709979997700 0.04883878372068499500 -0.18156839221560722000 "
        "-0.98216479887691122000 -0.0726637729648 0.0223360353405 0.614604845959"
    )
    K, R, T = middlebury_par_to_w2c([float(x) for x in line.split()])
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-6)
    X = np.array([-0.023, 0.045, 0.0])  # inside templeSR's bounding box
    x = K @ (R @ X + T)
    u, v = x[:2] / x[2]
    assert x[2] > 0 and 0 < u < 640 and 0 < v < 480


def test_colmap_quaternion_order(poses):
    R, _ = poses
    q = rotation_to_colmap_qvec(R)
    assert q.shape == (5, 4) and np.all(q[:, 0] >= 0)
    np.testing.assert_allclose(colmap_qvec_to_rotation(q), R, atol=1e-12)
    # 90 deg about z: qw = cos 45, qz = sin 45 (scalar first)
    Rz = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    np.testing.assert_allclose(rotation_to_colmap_qvec(Rz), [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-12)


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match="camera-to-world"):
        c2w_to_w2c(np.eye(3))
    with pytest.raises(ValueError, match="21"):
        middlebury_par_to_w2c(np.zeros(20))
    with pytest.raises(ValueError, match="qw qx qy qz"):
        colmap_qvec_to_rotation(np.zeros(3))
