"""Siamese viewpoint losses (paper sec. 3.2): l_R, l_T and their probabilistic versions L_R, L_T.

For a pair of frames (t, t') of one sequence, with predicted global poses g_hat = (R_hat, T_hat) and
the sequence's own poses g = (R, T) (world-to-camera), the relative motions
``R_t't = R_t' R_t^T``, ``T_t't = T_t' - R_t't T_t`` (:func:`vpdr.geometry.relative_pose`) are
invariant to the unknown per-sequence gauge h (g -> g h, the paper's eq. 1), so they can supervise a
network that predicts *absolute* poses:

- ``l_R = || log(R_hat_t't R_t't^T) ||_F`` (principal log) ``= sqrt(2) * angle`` of the residual
  rotation. The log is roma's (via :func:`vpdr.geometry.so3_log`): quaternion-based (Markley/Shepperd),
  its gradient is finite at the identity (it is 0 there: the norm's subgradient) and up to and at a
  rotation by pi (tests/losses/test_viewpoint.py checks both in float64), so no guard is needed.
- ``l_T = || T_hat_t't - T_t't ||``; for SfM sequences (unknown scale) both vectors are first
  l2-normalized, for metric (KinectFusion) sequences they are compared as they are.
- ``L_R = sqrt(2) l_R / sigma_R + log(sigma_R / sqrt(2))``: the negative log of an exponential density
  on l_R >= 0 with mean sigma_R / sqrt(2) (the paper's Laplace model; C_R = sigma_R / sqrt(2) makes it
  integrate to one over l_R >= 0), ``sigma_R = sigma_R,t + sigma_R,t'``. Minimized at
  sigma_R = sqrt(2) l_R.
- ``L_T = l_T^2 / (2 sigma_T^2) + 3 log sigma_T + 1.5 log(2 pi)``: the paper's eq. 3, an isotropic
  3-D Gaussian NLL, ``sigma_T = sigma_T,t + sigma_T,t'``. Minimized at sigma_T = l_T / sqrt(3).
"""

from __future__ import annotations

import math

import torch

from vpdr.geometry import relative_pose, so3_log
from vpdr.geometry.transform import normalize

_LOG_2PI = math.log(2.0 * math.pi)
_SQRT2 = math.sqrt(2.0)


def _check_pose(name: str, R: torch.Tensor, T: torch.Tensor) -> int:
    if R.ndim != 3 or R.shape[1:] != (3, 3) or T.shape != (R.shape[0], 3):
        raise ValueError(f"{name}: expected R (B, 3, 3) and T (B, 3), got {tuple(R.shape)} "
                         f"and {tuple(T.shape)}")
    return R.shape[0]


def _metric_mask(metric, B: int, device) -> torch.Tensor:
    m = torch.as_tensor(metric, dtype=torch.bool, device=device)
    if m.ndim == 0:
        m = m.expand(B)
    if m.shape != (B,):
        raise ValueError(f"metric: expected a bool or a (B={B},) bool tensor, got shape {tuple(m.shape)}")
    return m


def rotation_loss(R_hat_rel: torch.Tensor, R_rel: torch.Tensor) -> torch.Tensor:
    """``l_R = || log(R_hat_rel R_rel^T) ||_F = sqrt(2) * geodesic angle`` (radians * sqrt 2).

    Args:
        R_hat_rel, R_rel: (B, 3, 3) predicted and true relative rotations R_t't.

    Returns:
        (B,) l_R >= 0.
    """
    if R_hat_rel.shape != R_rel.shape or R_rel.shape[-2:] != (3, 3):
        raise ValueError(f"rotation_loss: expected two (B, 3, 3) tensors, got {tuple(R_hat_rel.shape)} "
                         f"and {tuple(R_rel.shape)}")
    # ||log R||_F for the skew matrix [w]_x is sqrt(2) |w|.
    return _SQRT2 * torch.linalg.vector_norm(so3_log(R_hat_rel @ R_rel.transpose(-1, -2)), dim=-1)


def translation_loss(T_hat_rel: torch.Tensor, T_rel: torch.Tensor, metric) -> torch.Tensor:
    """``l_T = || T_hat_rel - T_rel ||``, both l2-normalized where ``metric`` is False (SfM).

    Args:
        T_hat_rel, T_rel: (B, 3) predicted (network units) and true (sequence units) relative
            translations T_t't.
        metric: bool or (B,) bool; True = the sequence is metric (KinectFusion), compare raw vectors.

    Returns:
        (B,) l_T >= 0 (in [0, 2] for SfM pairs).
    """
    if T_hat_rel.shape != T_rel.shape or T_rel.ndim != 2 or T_rel.shape[-1] != 3:
        raise ValueError(f"translation_loss: expected two (B, 3) tensors, got {tuple(T_hat_rel.shape)} "
                         f"and {tuple(T_rel.shape)}")
    m = _metric_mask(metric, T_rel.shape[0], T_rel.device)[:, None]
    a = torch.where(m, T_hat_rel, normalize(T_hat_rel))
    b = torch.where(m, T_rel, normalize(T_rel))
    return torch.linalg.vector_norm(a - b, dim=-1)


def laplace_rotation_nll(l_R: torch.Tensor, sigma_R: torch.Tensor) -> torch.Tensor:
    """``L_R = sqrt(2) l_R / sigma_R + log(sigma_R / sqrt(2))``; shapes (B,) -> (B,)."""
    return _SQRT2 * l_R / sigma_R + torch.log(sigma_R / _SQRT2)


def gaussian_translation_nll(l_T: torch.Tensor, sigma_T: torch.Tensor) -> torch.Tensor:
    """``L_T = l_T^2 / (2 sigma_T^2) + 3 log sigma_T + 1.5 log 2 pi`` (paper eq. 3); (B,) -> (B,)."""
    return 0.5 * (l_T / sigma_T) ** 2 + 3.0 * torch.log(sigma_T) + 1.5 * _LOG_2PI


def pair_scale(R_t, T_t, R_u, T_u, T_hat_t, T_hat_u, eps: float = 1e-12) -> torch.Tensor:
    """Per-pair scale sample lambda_tt' = network units per sequence unit (supp. A.1), no gradient.

    ``lambda_tt' = || T_hat_u - R_ut T_hat_t || / || T_u - R_ut T_t ||`` with the *true* relative
    rotation R_ut = R_u R_t^T in both, as in supp. A.1. Supp. A.1 prints the inverse ratio; we use
    this orientation so that it matches the main paper's ``T_hat_t't = lambda T_t't`` and its depth
    loss ``|d - lambda^-1 d_hat|``: predicted = lambda * sequence units.

    Args:
        R_t, R_u: (B, 3, 3); T_t, T_u: (B, 3) the sequence's poses; T_hat_t, T_hat_u: (B, 3) predicted.

    Returns:
        (B,) lambda samples (NaN where the true baseline is shorter than ``eps``: no information).
    """
    with torch.no_grad():
        R_ut, T_ut = relative_pose(R_t, T_t, R_u, T_u)
        That_ut = T_hat_u - (R_ut @ T_hat_t[..., None])[..., 0]
        num = torch.linalg.vector_norm(That_ut, dim=-1)
        den = torch.linalg.vector_norm(T_ut, dim=-1)
        return torch.where(den > eps, num / den.clamp_min(eps), torch.full_like(den, float("nan")))


def viewpoint_loss(pred_t: dict, pred_u: dict, R_t: torch.Tensor, T_t: torch.Tensor, R_u: torch.Tensor,
                   T_u: torch.Tensor, metric, prob: bool = True) -> dict[str, torch.Tensor]:
    """All viewpoint losses for a batch of Siamese pairs (t, t'=u) drawn from single sequences.

    Args:
        pred_t, pred_u: network outputs for frames t and u with ``R`` (B, 3, 3), ``T`` (B, 3) and,
            when ``prob``, ``sigma_R`` (B,), ``sigma_T`` (B,).
        R_t, R_u: (B, 3, 3); T_t, T_u: (B, 3) the sequences' own world-to-camera poses.
        metric: bool or (B,) bool, True for metric (KinectFusion) sequences, False for SfM.
        prob: True = probabilistic L_R, L_T (the paper); False = the NoProb ablation (l_R, l_T).

    Returns:
        dict: ``loss_R``, ``loss_T`` scalars (batch means of L_R, L_T or of l_R, l_T) to be weighted
        by the trainer; per pair (B,): ``l_R``, ``l_T``, ``e_R_rel_deg`` (relative rotation error in
        degrees, no gradient) and ``lambda``
        (scale samples for :class:`vpdr.losses.ScaleTracker`, no gradient); when ``prob`` also
        ``L_R``, ``L_T``, ``sigma_R``, ``sigma_T`` (the pair's summed sigmas).
    """
    B = _check_pose("viewpoint_loss(R_t, T_t)", R_t, T_t)
    _check_pose("viewpoint_loss(R_u, T_u)", R_u, T_u)
    _check_pose("viewpoint_loss(pred_t)", pred_t["R"], pred_t["T"])
    _check_pose("viewpoint_loss(pred_u)", pred_u["R"], pred_u["T"])
    if pred_t["R"].shape[0] != B or pred_u["R"].shape[0] != B:
        raise ValueError(f"viewpoint_loss: predictions and poses have different batch sizes ({B})")
    dtype = pred_t["R"].dtype
    R_t, T_t, R_u, T_u = (x.to(dtype) for x in (R_t, T_t, R_u, T_u))
    Rh_ut, Th_ut = relative_pose(pred_t["R"], pred_t["T"], pred_u["R"], pred_u["T"])
    R_ut, T_ut = relative_pose(R_t, T_t, R_u, T_u)
    l_R = rotation_loss(Rh_ut, R_ut)
    l_T = translation_loss(Th_ut, T_ut, metric)
    out = {"l_R": l_R, "l_T": l_T, "e_R_rel_deg": torch.rad2deg(l_R.detach() / _SQRT2),
           "lambda": pair_scale(R_t, T_t, R_u, T_u, pred_t["T"], pred_u["T"])}
    if prob:
        sigma_R = pred_t["sigma_R"] + pred_u["sigma_R"]
        sigma_T = pred_t["sigma_T"] + pred_u["sigma_T"]
        out.update(L_R=laplace_rotation_nll(l_R, sigma_R), L_T=gaussian_translation_nll(l_T, sigma_T),
                   sigma_R=sigma_R, sigma_T=sigma_T)
        out.update(loss_R=out["L_R"].mean(), loss_T=out["L_T"].mean())
    else:
        out.update(loss_R=l_R.mean(), loss_T=l_T.mean())
    return out
