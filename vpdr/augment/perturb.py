"""Random camera perturbations for the augmentation, in the sample's camera frame.

A perturbation ``(dR, dT)`` is a rigid motion of camera-frame points: a point ``p_cam`` of the
original camera ``g = (R, T)`` has coordinates ``p_new = dR p_cam + dT`` in the new camera, so the
new camera is ``g* = (dR, dT) o g``: ``R* = dR R``, ``T* = dR T + dT``
(:func:`vpdr.geometry.compose_poses`). The new camera centre, in the *old* camera frame, is
``-dR^T dT``.
"""

from __future__ import annotations

import math

import torch

from vpdr.augment.config import AugmentConfig
from vpdr.geometry import so3_exp


def _random_rotvec(B: int, max_deg: float, generator: torch.Generator | None) -> torch.Tensor:
    """(B, 3) float64 rotation vectors: uniform axis, angle uniform in [0, max_deg] degrees."""
    axis = torch.randn(B, 3, generator=generator, dtype=torch.float64)
    axis = axis / axis.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    angle = torch.rand(B, 1, generator=generator, dtype=torch.float64) * math.radians(max_deg)
    return axis * angle


def sample_perturbation(B: int, depth_centre: torch.Tensor, cfg: AugmentConfig,
                        generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Draw ``B`` random camera motions (the composition of an orbit, a translation, a rotation).

    With ``c = (0, 0, d)`` the scene centre in the old camera frame (``d = depth_centre``):

    1. orbit about the scene centre: ``p1 = R_o (p - c) + c``, ``R_o`` of angle U[0, orbit_deg];
    2. camera translation by ``m`` (in the orbited camera's frame): ``p2 = p1 - m`` with
       ``m_x, m_y = d U[-t, t]`` and ``m_z = d (forward_bias + U[-t, t])``, ``t = translation``:
       ``m_z > 0`` moves the camera *forward* (towards the scene), so points get closer;
    3. rotation about the new camera centre: ``p_new = R_c p2``, ``R_c`` of angle U[0, rotation_deg].

    Hence ``dR = R_c R_o`` and ``dT = R_c (c - R_o c - m)``. With ``forward_bias > 0`` the z
    component of ``dT`` is mostly negative (``E[dT_z] ~ -forward_bias d`` for small angles).
    Rotation axes are uniform on the sphere.

    Args:
        B: number of perturbations.
        depth_centre: (B,) z-depth of the scene centre in each sample's camera, > 0 (any unit).
        cfg: the ranges (``rotation_deg``, ``orbit_deg``, ``translation``, ``forward_bias``).
        generator: a CPU ``torch.Generator`` for reproducible draws (draws are made on the CPU in
            float64 and moved to ``depth_centre``'s device and dtype, so they do not depend on it).

    Returns:
        dR: (B, 3, 3) rotations; dT: (B, 3) translations in the unit of ``depth_centre``.
    """
    if not isinstance(B, int) or B < 0:
        raise ValueError(f"B: expected a non-negative int, got {B!r}")
    if not isinstance(depth_centre, torch.Tensor) or tuple(depth_centre.shape) != (B,):
        raise ValueError(f"depth_centre: expected a tensor of shape ({B},), got "
                         f"{tuple(getattr(depth_centre, 'shape', ()))}")
    d = depth_centre.detach().to("cpu", torch.float64)
    if B and not bool(torch.all(torch.isfinite(d) & (d > 0))):
        raise ValueError("depth_centre: expected finite positive depths")
    R_o = so3_exp(_random_rotvec(B, cfg.orbit_deg, generator))
    R_c = so3_exp(_random_rotvec(B, cfg.rotation_deg, generator))
    u = torch.rand(B, 3, generator=generator, dtype=torch.float64) * 2.0 - 1.0
    m = d[:, None] * cfg.translation * u
    m[:, 2] += d * cfg.forward_bias
    c = torch.zeros(B, 3, dtype=torch.float64)
    c[:, 2] = d
    dR = R_c @ R_o
    dT = ((c - (R_o @ c[..., None])[..., 0] - m)[:, None, :] @ R_c.transpose(-1, -2))[:, 0]
    return dR.to(depth_centre), dT.to(depth_centre)


def scene_centre_depth(depth: torch.Tensor, valid: torch.Tensor | None = None, window: float = 0.5,
                       default: float = 1.0) -> torch.Tensor:
    """Median valid depth in the central ``window`` of each image: the scene-centre depth.

    Object-centric videos keep the object near the image centre, so this is the object distance.

    Args:
        depth: (B, H, W) z-depth, 0 or non-finite = invalid.
        valid: optional (B, H, W) bool mask of usable depth.
        window: fraction of H and W of the central window.
        default: returned for an image without any valid depth.

    Returns:
        (B,) depths (same dtype and device as ``depth``).
    """
    if depth.ndim != 3:
        raise ValueError(f"depth: expected (B, H, W), got {tuple(depth.shape)}")
    B, H, W = depth.shape
    ok = torch.isfinite(depth) & (depth > 0)
    if valid is not None:
        if tuple(valid.shape) != (B, H, W):
            raise ValueError(f"valid: expected {(B, H, W)}, got {tuple(valid.shape)}")
        ok &= valid.bool()
    h0, w0 = int(round(H * (1 - window) / 2)), int(round(W * (1 - window) / 2))
    h1, w1 = max(H - h0, h0 + 1), max(W - w0, w0 + 1)

    def masked_median(x, m):
        # NaN-aware median: nanmedian ignores the masked entries (rows without any give NaN)
        flat = torch.where(m, x, torch.nan).reshape(x.shape[0], -1)
        return flat.nanmedian(dim=1).values

    out = masked_median(depth[:, h0:h1, w0:w1], ok[:, h0:h1, w0:w1])
    whole = masked_median(depth, ok)
    out = torch.where(torch.isnan(out), whole, out)
    return torch.nan_to_num(out, nan=default)
