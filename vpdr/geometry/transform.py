"""Rigid transforms in the world-to-camera convention ``p_cam = R p_world + T``."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from vpdr.geometry._backend import check_shape, is_torch, xp_norm, xp_stack


def transform_points(R, T, X):
    """Apply ``x -> R x + T`` to points.

    Args:
        R: (..., 3, 3); T: (..., 3); X: (..., N, 3) points.

    Returns:
        (..., N, 3) transformed points.
    """
    check_shape("R", R, (3, 3))
    check_shape("T", T, (3,))
    check_shape("X", X, (3,))
    return X @ R.swapaxes(-1, -2) + T[..., None, :]


def invert_pose(R, T):
    """Inverse of ``g = (R, T)``: ``(R^T, -R^T T)`` (camera-to-world if g is world-to-camera)."""
    check_shape("R", R, (3, 3))
    check_shape("T", T, (3,))
    Rt = R.swapaxes(-1, -2)
    return Rt, -(Rt @ T[..., None])[..., 0]


def compose_poses(R1, T1, R2, T2):
    """Composition ``g1 o g2``: first ``g2``, then ``g1``; ``x -> R1 (R2 x + T2) + T1``.

    Returns:
        (R1 R2, R1 T2 + T1) with shapes (..., 3, 3), (..., 3).
    """
    return R1 @ R2, (R1 @ T2[..., None])[..., 0] + T1


def relative_pose(R_t, T_t, R_u, T_u):
    """Relative camera motion from frame t to frame u: ``g_u g_t^-1`` (the paper's eq. 1).

    ``R_ut = R_u R_t^T`` and ``T_ut = T_u - R_ut T_t``. It is unchanged when both poses are
    composed on the right with the same ``h in SE(3)`` (the per-sequence gauge).

    Args:
        R_t, R_u: (..., 3, 3); T_t, T_u: (..., 3).

    Returns:
        (R_ut (..., 3, 3), T_ut (..., 3)).
    """
    R_ut = R_u @ R_t.swapaxes(-1, -2)
    return R_ut, T_u - (R_ut @ T_t[..., None])[..., 0]


def camera_centre(R, T):
    """Camera centre in world coordinates, ``C = -R^T T``: (..., 3)."""
    check_shape("R", R, (3, 3))
    check_shape("T", T, (3,))
    return -(R.swapaxes(-1, -2) @ T[..., None])[..., 0]


def look_at(eye, target, up=(0.0, 0.0, 1.0)):
    """World-to-camera pose of an OpenCV camera at ``eye`` looking at ``target``.

    The camera's y axis (down in the image) points as far as possible against ``up``.

    Args:
        eye, target: (..., 3) NumPy arrays, world coordinates.
        up: (3,) world up direction.

    Returns:
        (R (..., 3, 3), T (..., 3)) float64.
    """
    eye = np.asarray(eye, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    up = np.broadcast_to(np.asarray(up, dtype=np.float64), eye.shape)
    z = target - eye
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    x = np.cross(z, up)  # right = forward x up
    nx = np.linalg.norm(x, axis=-1, keepdims=True)
    if np.any(nx < 1e-9):
        raise ValueError("look_at: viewing direction is parallel to 'up'")
    x = x / nx
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=-2)  # rows are the camera axes in world coordinates
    T = -(R @ eye[..., None])[..., 0]
    return R, T


def level_camera(R) -> np.ndarray:
    """World-to-camera rotation (3, 3) of an upright camera looking horizontally, where "up" is the
    mean up direction of the cameras ``R`` (N, 3, 3) (each camera's -y axis in world coordinates;
    filmed videos are held roughly upright, whatever the frame of their reconstruction).

    Its rows: x horizontal (world x, else world y, made orthogonal to up), y = -up, z = up x x.
    Raises ValueError when the cameras' up directions cancel out (no common up).
    """
    R = np.asarray(R, dtype=np.float64).reshape(-1, 3, 3)
    up = -R[:, 1, :].mean(0)
    if np.linalg.norm(up) < 0.1:
        raise ValueError(f"level_camera: the {len(R)} cameras share no up direction (mean -y axis "
                         f"{np.round(up, 3).tolist()}); are they upright?")
    up = up / np.linalg.norm(up)
    ref = np.eye(3)[0] if abs(up[0]) < 0.9 else np.eye(3)[1]
    x = ref - (ref @ up) * up
    x = x / np.linalg.norm(x)
    return np.stack([x, -up, np.cross(up, x)])


VIEWPOINT_EULER = "ZXY"  # SciPy's intrinsic order of R F^T: in-plane, elevation, azimuth


def viewpoint_angles(R, frame) -> np.ndarray:
    """Tulsiani & Malik's viewpoint of world-to-camera rotations about a level camera ``frame``:
    ``R = Rz(in-plane) Rx(elevation) Ry(azimuth) frame``.

    Args:
        R: (N, 3, 3) rotations; frame: (3, 3), e.g. :func:`level_camera` of the same cameras.

    Returns:
        (N, 3) radians in SciPy's ``"ZXY"`` order: in-plane and azimuth in [-pi, pi), elevation in
        [-pi/2, pi/2]. Turning the camera round the up direction changes the azimuth alone.
    """
    R = np.asarray(R, np.float64).reshape(-1, 3, 3)
    return Rotation.from_matrix(R @ np.asarray(frame, np.float64).T).as_euler(VIEWPOINT_EULER)


def viewpoint_rotation(angles, frame) -> np.ndarray:
    """Inverse of :func:`viewpoint_angles`: (N, 3) radians -> (N, 3, 3) world-to-camera rotations."""
    ang = np.asarray(angles, np.float64).reshape(-1, 3)
    return Rotation.from_euler(VIEWPOINT_EULER, ang).as_matrix() @ np.asarray(frame, np.float64)


def normalize(v, eps: float = 1e-12):
    """``v / ||v||`` along the last axis (safe at 0)."""
    n = xp_norm(v, axis=-1, keepdims=True)
    if is_torch(v):
        return v / n.clamp_min(eps)
    return v / np.maximum(n, eps)


__all__ = [
    "camera_centre",
    "compose_poses",
    "invert_pose",
    "look_at",
    "normalize",
    "relative_pose",
    "transform_points",
    "xp_stack",
]
