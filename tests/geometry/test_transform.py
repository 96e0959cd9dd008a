import numpy as np
import torch

from vpdr.geometry import (
    camera_centre,
    compose_poses,
    invert_pose,
    level_camera,
    look_at,
    random_rotation,
    relative_pose,
    transform_points,
    viewpoint_angles,
    viewpoint_rotation,
)


def test_invert_compose_identity(rng):
    R, T = random_rotation(rng, 5), rng.normal(size=(5, 3))
    Ri, Ti = invert_pose(R, T)
    R0, T0 = compose_poses(R, T, Ri, Ti)
    np.testing.assert_allclose(R0, np.broadcast_to(np.eye(3), (5, 3, 3)), atol=1e-12)
    np.testing.assert_allclose(T0, 0, atol=1e-12)


def test_camera_centre_maps_to_origin(rng):
    R, T = random_rotation(rng, 4), rng.normal(size=(4, 3))
    C = camera_centre(R, T)
    np.testing.assert_allclose(transform_points(R, T, C[:, None, :])[:, 0], 0, atol=1e-12)


def test_relative_pose_is_invariant_to_gauge(rng):
    """The paper's eq. 1: g_u g_t^-1 = (g_u h)(g_t h)^-1 for any h in SE(3)."""
    R, T = random_rotation(rng, 2), rng.normal(size=(2, 3))
    Rh, Th = random_rotation(rng), rng.normal(size=3)
    R2, T2 = compose_poses(R, T, Rh, Th)  # g h
    a = relative_pose(R[0], T[0], R[1], T[1])
    b = relative_pose(R2[0], T2[0], R2[1], T2[1])
    np.testing.assert_allclose(a[0], b[0], atol=1e-12)
    np.testing.assert_allclose(a[1], b[1], atol=1e-12)


def test_torch_and_numpy_agree(rng):
    R, T = random_rotation(rng, 3), rng.normal(size=(3, 3))
    X = rng.normal(size=(3, 7, 3))
    np.testing.assert_allclose(
        transform_points(torch.from_numpy(R), torch.from_numpy(T), torch.from_numpy(X)).numpy(),
        transform_points(R, T, X), atol=1e-12)


def test_look_at_points_the_optical_axis_at_the_target():
    R, T = look_at(np.array([3.0, 0.0, 1.0]), np.array([0.0, 0.0, 0.0]))
    p = transform_points(R, T, np.zeros((1, 3)))[0]
    assert abs(p[0]) < 1e-12 and abs(p[1]) < 1e-12 and p[2] > 0
    # world up (z) appears upwards in the image (negative camera y)
    up = transform_points(R, T, np.array([[0.0, 0.0, 1.0]]))[0] - p
    assert up[1] < 0
    np.testing.assert_allclose(camera_centre(R, T), [3.0, 0.0, 1.0], atol=1e-12)


def test_level_camera_finds_the_up_of_a_walk_around_in_any_gauge(rng):
    """Cameras round an object, world y up (not z), seen through a random rotation of the world: the
    level camera's -y axis is the walk-around's up, its rows orthonormal and right-handed."""
    az = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    eye = np.stack([3 * np.cos(az), 1.0 + 0.3 * np.sin(3 * az), 3 * np.sin(az)], 1)
    R, _ = look_at(eye, np.zeros(3), up=(0.0, 1.0, 0.0))
    G = random_rotation(rng, 1)[0]  # world -> gauge: the cameras become R G^T
    F = level_camera(R @ G.T)
    np.testing.assert_allclose(F @ F.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(F) > 0
    up = G @ np.array([0.0, 1.0, 0.0])
    assert np.rad2deg(np.arccos(np.clip(-F[1] @ up, -1, 1))) < 2.0  # tilts of +-0.3 average out
    with np.testing.assert_raises(ValueError):
        level_camera(np.concatenate([R, R @ np.diag([1.0, -1.0, -1.0])]))  # half upside down: no up


def test_viewpoint_angles_round_trip_and_a_turn_about_up_is_an_azimuth_change(rng):
    """Cameras at random heights round a z-up object: the level camera's angles give R back, the
    elevation follows the height, and turning the camera 180 deg about up moves the azimuth alone."""
    az = rng.uniform(0, 2 * np.pi, 30)
    eye = np.stack([3 * np.cos(az), 3 * np.sin(az), rng.uniform(0.2, 2.0, 30)], 1)
    R, _ = look_at(eye, np.zeros(3))
    ring = np.stack([np.cos(az), np.sin(az), 0 * az], 1)
    F = level_camera(look_at(ring, np.zeros(3))[0])  # horizontal cameras: up is exactly z
    ang = viewpoint_angles(R, F)
    np.testing.assert_allclose(viewpoint_rotation(ang, F), R, atol=1e-9)
    elev = np.abs(np.rad2deg(ang[:, 1]))
    np.testing.assert_allclose(elev, np.rad2deg(np.arctan2(eye[:, 2], 3.0)), atol=1e-6)  # look_at: no roll
    turned, _ = look_at(eye * [-1, -1, 1], np.zeros(3))  # the other side, same height
    d = viewpoint_angles(turned, F) - ang
    np.testing.assert_allclose(d[:, :2], 0, atol=1e-9)
    np.testing.assert_allclose(np.abs(np.angle(np.exp(1j * d[:, 2]))), np.pi, atol=1e-9)
