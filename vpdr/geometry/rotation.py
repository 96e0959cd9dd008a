"""Rotations: SO(3) exp/log, geodesic angle, 6D parametrization, random rotations.

The SO(3) maps come from well-kept libraries: ``roma`` for torch (differentiable, stable near 0
and pi) and ``scipy.spatial.transform.Rotation`` for NumPy.
"""

from __future__ import annotations

import numpy as np
import roma
import torch
from scipy.spatial.transform import Rotation

from vpdr.geometry._backend import check_shape, is_torch


def so3_log(R):
    """Principal logarithm of rotations as rotation vectors (axis * angle).

    Args:
        R: (..., 3, 3) rotation matrices.

    Returns:
        (..., 3) rotation vectors, angle in radians in [0, pi].
    """
    check_shape("R", R, (3, 3))
    if is_torch(R):
        return roma.rotmat_to_rotvec(R)
    R = np.asarray(R, dtype=np.float64)
    return Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec().reshape(R.shape[:-1])


def so3_exp(w):
    """Exponential map: rotation vectors (..., 3) to rotation matrices (..., 3, 3)."""
    check_shape("w", w, (3,))
    if is_torch(w):
        return roma.rotvec_to_rotmat(w)
    w = np.asarray(w, dtype=np.float64)
    return Rotation.from_rotvec(w.reshape(-1, 3)).as_matrix().reshape(w.shape + (3,))


def geodesic_angle(R1, R2=None):
    """Angle of the rotation ``R1 R2^T`` in radians (of ``R1`` if ``R2`` is None).

    This is the paper's ``e_R = 2^(-1/2) || log(R1 R2^T) ||_F``: for a rotation by angle theta,
    ``|| log R ||_F = sqrt(2) * theta``.

    Args:
        R1, R2: (..., 3, 3) rotation matrices.

    Returns:
        (...) angles in radians, in [0, pi].
    """
    check_shape("R1", R1, (3, 3))
    Rd = R1 if R2 is None else R1 @ R2.swapaxes(-1, -2)
    if is_torch(Rd):
        return roma.rotmat_geodesic_distance(Rd, torch.eye(3, dtype=Rd.dtype, device=Rd.device))
    # arccos of the trace is inaccurate near 0 and pi; the rotation vector is not.
    return np.linalg.norm(so3_log(Rd), axis=-1)


def rotation_6d_to_matrix(x):
    """Continuous 6D rotation representation (Zhou et al., CVPR 2019) to matrices.

    The two 3-vectors are orthonormalized by Gram-Schmidt and become the first two *columns*;
    the third is their cross product.

    Args:
        x: (..., 6) torch tensor.

    Returns:
        (..., 3, 3) rotation matrices.
    """
    check_shape("x", x, (6,))
    return roma.special_gramschmidt(x.reshape(*x.shape[:-1], 2, 3).swapaxes(-1, -2))


def random_rotation(rng: np.random.Generator, n: int | None = None, max_angle: float | None = None):
    """Random rotation(s) as NumPy arrays.

    Args:
        rng: the seeded generator to draw from.
        n: number of rotations; None returns a single (3, 3) matrix.
        max_angle: if given (radians), draw a uniform random axis and an angle uniform in
            [0, max_angle]; else draw uniformly on SO(3).

    Returns:
        (3, 3) or (n, 3, 3) float64 rotation matrices.
    """
    m = 1 if n is None else n
    if max_angle is None:
        R = Rotation.random(m, random_state=rng).as_matrix()
    else:
        axis = rng.normal(size=(m, 3))
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        angle = rng.uniform(0.0, max_angle, size=(m, 1))
        R = Rotation.from_rotvec(axis * angle).as_matrix()
    return R[0] if n is None else R
