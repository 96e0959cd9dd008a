"""Pose metrics: absolute errors after the global similarity T_G, relative errors, AP."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from sklearn.metrics import average_precision_score

from vpdr.geometry import camera_centre, geodesic_angle, relative_pose, umeyama


@dataclass
class GlobalSimilarity:
    """T_G = (R_G, T_G, s_G) of supplementary B.3: ``R_pred (R_G X + T_G) + s_G T_pred = R* X + T*``."""

    R_G: np.ndarray  # (3, 3)
    T_G: np.ndarray  # (3,)
    s_G: float


def fit_global_similarity(R_gt, T_gt, R_pred, T_pred, with_scale: bool = True) -> GlobalSimilarity:
    """Fit T_G by Umeyama on camera centres: ``(R_G C*_i + T_G) / s_G ~ C_pred_i`` (supp. eq. 3).

    Args:
        R_gt, R_pred: (N, 3, 3); T_gt, T_pred: (N, 3) world-to-camera poses.
        with_scale: estimate s_G (False for metric data such as LDOS, where s_G = 1).
    """
    C_gt = camera_centre(np.asarray(R_gt, np.float64), np.asarray(T_gt, np.float64))
    C_pr = camera_centre(np.asarray(R_pred, np.float64), np.asarray(T_pred, np.float64))
    s, R, t = umeyama(C_gt, C_pr, with_scale=with_scale)  # C_pred ~ s R C_gt + t
    s_G = 1.0 / s
    return GlobalSimilarity(R_G=R, T_G=t * s_G, s_G=s_G)


def adjust_poses(R_pred, T_pred, tg: GlobalSimilarity):
    """``g_ADJUST = (R_pred R_G, R_pred T_G + s_G T_pred)``: predictions in the GT frame."""
    R_pred = np.asarray(R_pred, np.float64)
    return R_pred @ tg.R_G, (R_pred @ tg.T_G) + tg.s_G * np.asarray(T_pred, np.float64)


def absolute_pose_errors(R_gt, T_gt, R_pred, T_pred, tg: GlobalSimilarity):
    """Per-image e_R (degrees) and e_C (GT units) after adjusting predictions with ``tg``.

    Returns:
        (e_R (N,), e_C (N,)).
    """
    Ra, Ta = adjust_poses(R_pred, T_pred, tg)
    e_R = np.rad2deg(geodesic_angle(np.asarray(R_gt, np.float64), Ra))
    e_C = np.linalg.norm(camera_centre(Ra, Ta) - camera_centre(np.asarray(R_gt), np.asarray(T_gt)), axis=1)
    return e_R, e_C


def median_camera_distance(R, T) -> float:
    """Median distance of the cameras (R: (N, 3, 3), T: (N, 3)) from the world origin (the object's
    centre in the GT frame), in the poses' units: the scale e_C is read against (AP_eC, e_C_rel)."""
    return float(np.median(np.linalg.norm(camera_centre(np.asarray(R, np.float64), np.asarray(T, np.float64)),
                                          axis=1)))


def _unit(v):
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def relative_pose_errors(R_gt, T_gt, R_pred, T_pred, pairs=None, max_pairs: int | None = 200_000,
                         rng: np.random.Generator | None = None):
    """e_R^rel (degrees) and e_T^rel over image pairs (all pairs i < j unless ``pairs`` given).

    Both relative translations are l2-normalized (invariant to the scale of T_G). With more than
    ``max_pairs`` pairs, a seeded random subset is used.

    Returns:
        (e_R_rel (P,), e_T_rel (P,)).
    """
    R_gt, T_gt = np.asarray(R_gt, np.float64), np.asarray(T_gt, np.float64)
    R_pred, T_pred = np.asarray(R_pred, np.float64), np.asarray(T_pred, np.float64)
    if pairs is None:
        i, j = np.triu_indices(len(R_gt), k=1)
        if max_pairs is not None and len(i) > max_pairs:
            sel = (rng or np.random.default_rng(0)).choice(len(i), max_pairs, replace=False)
            i, j = i[sel], j[sel]
    else:
        i, j = np.asarray(pairs).T
    Rg, Tg = relative_pose(R_gt[i], T_gt[i], R_gt[j], T_gt[j])
    Rp, Tp = relative_pose(R_pred[i], T_pred[i], R_pred[j], T_pred[j])
    e_R = np.rad2deg(geodesic_angle(Rg, Rp))
    e_T = np.linalg.norm(_unit(Tp) - _unit(Tg), axis=1)
    return e_R, e_T


def average_precision(confidence, accurate) -> float:
    """AP of predictions ranked by decreasing ``confidence``, positives = ``accurate`` (bool).

    Returns 0 when no prediction is accurate (nothing can be retrieved).
    """
    accurate = np.asarray(accurate, dtype=bool)
    if not accurate.any():
        return 0.0
    return float(average_precision_score(accurate, np.asarray(confidence, np.float64)))


AVP_BINS = (4, 8, 16, 24)
"""Azimuth resolutions of Pascal3D+'s AVP (Xiang et al. 2014; supplementary B.2 reports 4)."""


def azimuth_bins(azimuth_deg, n_bins: int) -> np.ndarray:
    """Bin index (0..n_bins-1) of azimuths (degrees) in Pascal3D+'s ``n_bins`` bins, centred on
    0, 360 / n_bins, ...: bin 0 holds [-180 / n_bins, 180 / n_bins) (the toolbox puts an azimuth
    exactly on the last bin's upper edge in the last bin; the difference is on a set of measure 0)."""
    width = 360.0 / n_bins
    a = np.mod(np.asarray(azimuth_deg, np.float64), 360.0)
    return (np.floor((a + width / 2) / width).astype(int)) % n_bins


def voc_ap(recall, precision) -> float:
    """PASCAL VOC's interpolated AP (VOCdevkit's ``VOCap``): the area under the precision envelope
    (the best precision at any recall at least as large) over the recall steps. Hand-written:
    sklearn's average_precision_score is the non-interpolated AP with recall over positives only."""
    mrec = np.concatenate([[0.0], np.asarray(recall, np.float64), [1.0]])
    mpre = np.concatenate([[0.0], np.asarray(precision, np.float64), [0.0]])
    mpre = np.maximum.accumulate(mpre[::-1])[::-1]
    i = np.flatnonzero(mrec[1:] != mrec[:-1]) + 1
    return float(np.sum((mrec[i] - mrec[i - 1]) * mpre[i]))


def average_viewpoint_precision(confidence, azimuth_gt_deg, azimuth_pred_deg, n_bins: int) -> float:
    """AVP (Xiang et al. 2014, supplementary B.2) on the given boxes: every test object is one
    correct detection, ranked by decreasing ``confidence``; a detection counts for the viewpoint
    precision when its azimuth falls in the ground truth's bin. As the Pascal3D+ evaluation code,
    AVP = VOC AP of (recall = detections so far / objects, viewpoint precision = correct
    viewpoints so far / detections so far). Ties in ``confidence`` keep the input order.

    Args:
        confidence, azimuth_gt_deg, azimuth_pred_deg: (N,); azimuths in degrees.

    Returns:
        AVP in [0, 1] (0 for no object).
    """
    conf = np.asarray(confidence, np.float64)
    gt, pred = np.asarray(azimuth_gt_deg, np.float64), np.asarray(azimuth_pred_deg, np.float64)
    if conf.ndim != 1 or gt.shape != conf.shape or pred.shape != conf.shape:
        raise ValueError(f"confidence, azimuths: expected (N,) each, got {conf.shape}, {gt.shape}, {pred.shape}")
    n = len(conf)
    if n == 0:
        return 0.0
    order = np.argsort(-conf, kind="stable")
    correct = (azimuth_bins(gt, n_bins) == azimuth_bins(pred, n_bins))[order]
    k = np.arange(1, n + 1)
    return voc_ap(k / n, np.cumsum(correct) / k)
