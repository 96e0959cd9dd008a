"""Similarity alignment (Umeyama) and Sim(3) alignment of camera trajectories."""

from __future__ import annotations

import numpy as np

from vpdr.geometry.transform import camera_centre


def umeyama(src: np.ndarray, dst: np.ndarray, with_scale: bool = True):
    """Least-squares similarity ``dst ~ s R src + t`` (Umeyama, PAMI 1991).

    Written by hand: SciPy's ``Rotation.align_vectors`` solves rotation only, and the
    implementations that include scale (scikit-image, Open3D) are private or need
    correspondences in their own types. ~15 lines of closed-form SVD.

    Args:
        src, dst: (N, 3) corresponding points, N >= 3 and not collinear.
        with_scale: estimate s (else s = 1, a rigid fit).

    Returns:
        (s: float, R: (3, 3), t: (3,)).
    """
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3 or src.shape[0] < 3:
        raise ValueError(f"umeyama: expected two (N>=3, 3) arrays, got {src.shape} and {dst.shape}")
    mu_s, mu_d = src.mean(0), dst.mean(0)
    xs, xd = src - mu_s, dst - mu_d
    cov = xd.T @ xs / len(src)
    U, S, Vt = np.linalg.svd(cov)
    E = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        E[2, 2] = -1.0
    R = U @ E @ Vt
    var_s = (xs**2).sum() / len(src)
    s = float(np.trace(np.diag(S) @ E) / var_s) if with_scale else 1.0
    t = mu_d - s * R @ mu_s
    return s, R, t


def align_poses_sim3(R_est, T_est, R_ref, T_ref, with_scale: bool = True, fit_mask=None):
    """Express estimated cameras in the reference frame by a similarity fitted on centres.

    Fits ``C_ref ~ s R_a C_est + t`` (Umeyama on camera centres, as in the paper's supp. B.3)
    and returns the estimated poses moved into the reference world frame and units:
    ``R' = R_est R_a^T``, ``T' = s T_est - R' t``.

    Args:
        R_est, R_ref: (N, 3, 3); T_est, T_ref: (N, 3) world-to-camera poses.
        with_scale: similarity (SfM) or rigid (metric data) fit.
        fit_mask: optional (N,) bool, the cameras used for the fit (default: all).
        est_axis_length: L given in the *estimate's* units instead (e.g. its median depth, SfM
            units); converted with the scale of the centres' fit. Overrides ``axis_length``.

    Returns:
        dict with ``R`` (N, 3, 3), ``T`` (N, 3) aligned poses and the fit ``s``, ``R_a``, ``t``.
    """
    C_est = camera_centre(np.asarray(R_est), np.asarray(T_est))
    C_ref = camera_centre(np.asarray(R_ref), np.asarray(T_ref))
    m = slice(None) if fit_mask is None else np.asarray(fit_mask, dtype=bool)
    s, R_a, t = umeyama(C_est[m], C_ref[m], with_scale=with_scale)
    R_new = np.asarray(R_est) @ R_a.T
    T_new = s * np.asarray(T_est) - (R_new @ t[:, None])[..., 0]
    return {"R": R_new, "T": T_new, "s": s, "R_a": R_a, "t": t}


def align_poses_axes(R_est, T_est, R_ref, T_ref, with_scale: bool = True, axis_length: float | None = None,
                     fit_mask=None, est_axis_length: float | None = None):
    """Like :func:`align_poses_sim3`, but fitted on camera centres *and* on one point along each
    camera axis (``C + L r_k`` for the rows ``r_k`` of R, ``L`` = ``axis_length``).

    Fitted on centres alone, the rotation about a nearly straight or planar camera path (a short arc,
    a hand-held pass) is barely constrained and leaks into the rotation errors (7-Scenes frames
    0-149: 6.5 degrees from the alignment alone, 0.9 with the axes). The axis points pin it down.

    Args:
        R_est, R_ref: (N, 3, 3); T_est, T_ref: (N, 3) world-to-camera poses.
        with_scale: similarity (SfM) or rigid (metric data) fit.
        axis_length: L in the reference's units; None: the reference path's RMS radius about its
            mean (at least the mean camera step); 0: centres only (= :func:`align_poses_sim3`).
        fit_mask: optional (N,) bool, the cameras used for the fit (default: all).
        est_axis_length: L given in the *estimate's* units instead (e.g. its median depth, SfM
            units); converted with the scale of the centres' fit. Overrides ``axis_length``.

    Returns:
        dict with ``R`` (N, 3, 3), ``T`` (N, 3) aligned poses, the fit ``s``, ``R_a``, ``t``
        (``X_ref = s R_a X_est + t``) and the ``axis_length`` used.
    """
    R_est, T_est, R_ref, T_ref = (np.asarray(a, np.float64) for a in (R_est, T_est, R_ref, T_ref))
    m = np.ones(len(R_est), bool) if fit_mask is None else np.asarray(fit_mask, dtype=bool)
    C, C_ref = camera_centre(R_est[m], T_est[m]), camera_centre(R_ref[m], T_ref[m])
    a0 = align_poses_sim3(R_est, T_est, R_ref, T_ref, with_scale=with_scale, fit_mask=m)
    if est_axis_length is not None:
        axis_length = float(est_axis_length) * (a0["s"] if with_scale else 1.0)
    if axis_length is None:
        radius = float(np.sqrt(np.mean(np.sum((C_ref - C_ref.mean(0)) ** 2, -1))))
        step = float(np.mean(np.linalg.norm(np.diff(C_ref, axis=0), axis=-1))) if len(C_ref) > 1 else 0.0
        axis_length = max(radius, step, 1e-9)
    if axis_length <= 0:
        return {**a0, "axis_length": 0.0}
    # the estimate's axis points at its own scale, so that a similarity fit stays consistent
    L_est = axis_length / (a0["s"] if with_scale else 1.0)
    src = np.concatenate([C] + [C + L_est * R_est[m][:, k] for k in range(3)])
    dst = np.concatenate([C_ref] + [C_ref + axis_length * R_ref[m][:, k] for k in range(3)])
    s, R_a, t = umeyama(src, dst, with_scale=with_scale)
    R_new = R_est @ R_a.T
    T_new = s * T_est - (R_new @ t[:, None])[..., 0]
    return {"R": R_new, "T": T_new, "s": s, "R_a": R_a, "t": t, "axis_length": float(axis_length)}
