"""Pinhole cameras: intrinsics, projection, back-projection.

Pixel centres are at integer coordinates (OpenCV). ``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``.
"""

from __future__ import annotations

import numpy as np
import torch

from vpdr.geometry._backend import check_shape, is_torch, xp_stack


def intrinsics_matrix(fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """(3, 3) float64 pinhole matrix (OpenCV pixel centres)."""
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]], dtype=np.float64)


def colmap_to_opencv_intrinsics(K):
    """COLMAP puts pixel centres at +0.5: ``cx_opencv = cx_colmap - 0.5`` (same for cy)."""
    K = K.copy() if not is_torch(K) else K.clone()
    K[..., 0, 2] -= 0.5
    K[..., 1, 2] -= 0.5
    return K


def opencv_to_colmap_intrinsics(K):
    """Inverse of :func:`colmap_to_opencv_intrinsics` (also Open3D's TSDF/raycasting convention)."""
    K = K.copy() if not is_torch(K) else K.clone()
    K[..., 0, 2] += 0.5
    K[..., 1, 2] += 0.5
    return K


def scale_intrinsics(K, sx: float, sy: float):
    """Intrinsics after resizing the image by factors ``(sx, sy)`` (new_size / old_size).

    With integer pixel centres, a pixel edge at ``u = -0.5`` stays an edge, so
    ``cx' = sx (cx + 0.5) - 0.5``.
    """
    check_shape("K", K, (3, 3))
    K = K.copy() if not is_torch(K) else K.clone()
    K[..., 0, 0] *= sx
    K[..., 0, 1] *= sx
    K[..., 1, 1] *= sy
    K[..., 0, 2] = sx * (K[..., 0, 2] + 0.5) - 0.5
    K[..., 1, 2] = sy * (K[..., 1, 2] + 0.5) - 0.5
    return K


def crop_intrinsics(K, x0: float, y0: float):
    """Intrinsics after cropping the image so that pixel ``(x0, y0)`` becomes ``(0, 0)``."""
    check_shape("K", K, (3, 3))
    K = K.copy() if not is_torch(K) else K.clone()
    K[..., 0, 2] -= x0
    K[..., 1, 2] -= y0
    return K


def project(K, X):
    """Project camera-frame points to pixels.

    Args:
        K: (..., 3, 3) intrinsics.
        X: (..., N, 3) points in the camera frame.

    Returns:
        uv: (..., N, 2) pixel coordinates; z: (..., N) depths. Points behind the camera
        (z <= 0) get non-finite or meaningless uv: mask them with ``z > 0``.
    """
    check_shape("K", K, (3, 3))
    check_shape("X", X, (3,))
    x = X @ K.swapaxes(-1, -2)
    z = X[..., 2]
    return x[..., :2] / x[..., 2:3], z


def pixel_grid(H: int, W: int, like=None):
    """(H, W, 2) pixel coordinates (u, v) of pixel centres, as NumPy or like ``like``."""
    if like is not None and is_torch(like):
        v, u = torch.meshgrid(
            torch.arange(H, dtype=like.dtype, device=like.device),
            torch.arange(W, dtype=like.dtype, device=like.device),
            indexing="ij",
        )
        return torch.stack([u, v], dim=-1)
    v, u = np.meshgrid(np.arange(H, dtype=np.float64), np.arange(W, dtype=np.float64), indexing="ij")
    return np.stack([u, v], axis=-1)


def depth_to_points(D, K):
    """Back-project a z-depth map into camera-frame points.

    Args:
        D: (..., H, W) z-depth (any unit; 0 or non-finite marks invalid pixels).
        K: (..., 3, 3) intrinsics.

    Returns:
        (..., H, W, 3) points in the camera frame, same unit as ``D``.
    """
    check_shape("K", K, (3, 3))
    H, W = D.shape[-2:]
    uv = pixel_grid(H, W, like=D)
    fx = K[..., 0, 0][..., None, None]
    fy = K[..., 1, 1][..., None, None]
    cx = K[..., 0, 2][..., None, None]
    cy = K[..., 1, 2][..., None, None]
    x = (uv[..., 0] - cx) / fx * D
    y = (uv[..., 1] - cy) / fy * D
    return xp_stack([x, y, D * 1.0], axis=-1)
