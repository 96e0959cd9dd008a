"""Conversions between other tools' camera conventions and the project's.

The project's pose is world-to-camera ``(R, T)``, ``p_cam = R p_world + T``, OpenCV camera axes
(x right, y down, z forward). Other formats:

- 7-Scenes / tsdf-fusion ``*.pose.txt``: a 4x4 **camera-to-world** matrix, OpenCV axes, metres.
- Middlebury multi-view ``*_par.txt``: ``name k11..k33 r11..r33 t1 t2 t3``, ``P = K [R | t]``
  (world-to-camera, OpenCV axes; OpenCV pixel centres).
- nerfstudio / instant-ngp ``transforms.json``: 4x4 **camera-to-world** ``transform_matrix`` with
  OpenGL camera axes (x right, y up, z backward), i.e. the OpenCV axes with y and z negated.
- COLMAP ``images.txt``: world-to-camera quaternion in the order ``qw qx qy qz`` and ``t``.

Functions are named ``<from>_to_<to>``. All take NumPy arrays with optional leading batch
dimensions and return float64.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

# OpenGL camera axes = OpenCV camera axes with y and z flipped (the same matrix both ways).
_FLIP_YZ = np.diag([1.0, -1.0, -1.0])


def _as_pose(R, T):
    R = np.asarray(R, dtype=np.float64)
    T = np.asarray(T, dtype=np.float64)
    if R.shape[-2:] != (3, 3) or T.shape[-1:] != (3,) or R.shape[:-2] != T.shape[:-1]:
        raise ValueError(
            f"R, T: expected (..., 3, 3) and (..., 3) with equal batch shapes, got {R.shape} and {T.shape}"
        )
    return R, T


def _as_matrix(M):
    M = np.asarray(M, dtype=np.float64)
    if M.shape[-2:] not in ((4, 4), (3, 4)):
        raise ValueError(f"M: expected (..., 4, 4) or (..., 3, 4) camera-to-world matrices, got {M.shape}")
    return M


def c2w_to_w2c(M):
    """Camera-to-world 4x4 (OpenCV axes, e.g. 7-Scenes ``.pose.txt``) to world-to-camera (R, T).

    Args:
        M: (..., 4, 4) or (..., 3, 4) camera-to-world ``[R_cw | C]``.

    Returns:
        (R (..., 3, 3), T (..., 3)) with ``R = R_cw^T``, ``T = -R_cw^T C``.
    """
    M = _as_matrix(M)
    Rcw, C = M[..., :3, :3], M[..., :3, 3]
    R = Rcw.swapaxes(-1, -2)
    return R, -(R @ C[..., None])[..., 0]


def w2c_to_c2w(R, T):
    """World-to-camera (R, T) to a camera-to-world (..., 4, 4) matrix, OpenCV axes."""
    R, T = _as_pose(R, T)
    M = np.zeros(R.shape[:-2] + (4, 4))
    Rt = R.swapaxes(-1, -2)
    M[..., :3, :3] = Rt
    M[..., :3, 3] = -(Rt @ T[..., None])[..., 0]
    M[..., 3, 3] = 1.0
    return M


def opengl_c2w_to_w2c(M):
    """nerfstudio / instant-ngp camera-to-world (OpenGL axes: x right, y up, z back) to OpenCV (R, T).

    Args:
        M: (..., 4, 4) or (..., 3, 4) ``transform_matrix``.

    Returns:
        (R (..., 3, 3), T (..., 3)) world-to-camera, OpenCV axes (same world frame and units).
    """
    M = _as_matrix(M).copy()
    M[..., :3, :3] = M[..., :3, :3] @ _FLIP_YZ  # camera axes OpenGL -> OpenCV (columns y, z negated)
    return c2w_to_w2c(M)


def w2c_to_opengl_c2w(R, T):
    """World-to-camera (R, T), OpenCV axes, to a nerfstudio camera-to-world (..., 4, 4), OpenGL axes."""
    M = w2c_to_c2w(R, T)
    M[..., :3, :3] = M[..., :3, :3] @ _FLIP_YZ
    return M


def middlebury_par_to_w2c(values):
    """One Middlebury ``*_par.txt`` line's 21 numbers (``k11..k33 r11..r33 t1 t2 t3``) to (K, R, T).

    ``P = K [R | t]`` is already world-to-camera with OpenCV axes and pixel centres.

    Args:
        values: (..., 21) numbers (the line without its image name).

    Returns:
        (K (..., 3, 3), R (..., 3, 3), T (..., 3)).
    """
    v = np.asarray(values, dtype=np.float64)
    if v.shape[-1:] != (21,):
        raise ValueError(f"values: expected (..., 21) numbers (k11..k33 r11..r33 t1 t2 t3), got {v.shape}")
    K = v[..., :9].reshape(v.shape[:-1] + (3, 3))
    R = v[..., 9:18].reshape(v.shape[:-1] + (3, 3))
    return K, R, v[..., 18:21].copy()


def w2c_to_middlebury_par(K, R, T):
    """Inverse of :func:`middlebury_par_to_w2c`: (..., 21) numbers ``k11..k33 r11..r33 t1 t2 t3``."""
    R, T = _as_pose(R, T)
    K = np.broadcast_to(np.asarray(K, dtype=np.float64), R.shape)
    return np.concatenate([K.reshape(K.shape[:-2] + (9,)), R.reshape(R.shape[:-2] + (9,)), T], axis=-1)


def rotation_to_colmap_qvec(R):
    """Rotation matrices (..., 3, 3) to COLMAP quaternions (..., 4) in the order qw, qx, qy, qz (qw >= 0)."""
    R = np.asarray(R, dtype=np.float64)
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"R: expected (..., 3, 3), got {R.shape}")
    q = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat(scalar_first=True)
    q = np.where(q[:, :1] < 0, -q, q)  # one sign for the same rotation, as COLMAP writes it
    return q.reshape(R.shape[:-2] + (4,))


def colmap_qvec_to_rotation(q):
    """COLMAP quaternions (..., 4) ``qw qx qy qz`` (any norm) to rotation matrices (..., 3, 3)."""
    q = np.asarray(q, dtype=np.float64)
    if q.shape[-1:] != (4,):
        raise ValueError(f"q: expected (..., 4) qw qx qy qz, got {q.shape}")
    return Rotation.from_quat(q.reshape(-1, 4), scalar_first=True).as_matrix().reshape(q.shape[:-1] + (3, 3))


__all__ = [
    "c2w_to_w2c",
    "colmap_qvec_to_rotation",
    "middlebury_par_to_w2c",
    "opengl_c2w_to_w2c",
    "rotation_to_colmap_qvec",
    "w2c_to_c2w",
    "w2c_to_middlebury_par",
    "w2c_to_opengl_c2w",
]
