"""Quality gate of a reconstructed sequence: figures that need no ground truth, a pass/exclude
decision with a stated reason, and (synthetic data) errors against the ground truth.

Ground-truth-free checks: the registered fraction, SfM's 3D points per registered image and
reprojection error (SfM's own check of its model, the link ratio, is in
:mod:`vpdr.reconstruct.sfm`), depth coverage, and for RGBD tracking the agreement of consecutive
frames at the tracked poses (:func:`frame_agreement`). The camera-path instability of Sedaghat &
Brox -- (max - median) / mean of consecutive camera steps -- is reported but not checked by
default: real hand-held captures are uneven (RedKitchen: 4.1 on its reference path, 1.5 on its
good SfM model), while a wrong model can be even.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vpdr.geometry import (
    align_poses_axes,
    camera_centre,
    depth_to_points,
    geodesic_angle,
    project,
    relative_pose,
    transform_points,
)


@dataclass
class QualityConfig:
    """Thresholds below which a sequence is excluded from training."""

    min_registered_fraction: float = 0.8  # registered / input frames
    max_reprojection_error_px: float = 2.0  # mean SfM reprojection error
    # (max - median) / mean of per-source-frame camera steps: off by default (see the module doc);
    # 0.5 suits an even turntable-like capture
    max_path_instability: float = float("inf")
    # RGBD: min over consecutive frames of frame_agreement (good tracks 0.81-0.83 on the synthetic
    # chair, 0.65 on RedKitchen's reference path; a 3-degree pose break 0.43-0.44 / 0.24)
    min_frame_agreement: float = 0.5
    min_points_per_image: float = 15.0  # SfM 3D points per registered image (good >= 21, garbage <= 8.3)
    min_depth_coverage: float = 0.2  # mean fraction of pixels with valid depth
    min_frames: int = 5  # fewer usable frames than this cannot train a Siamese pair sampler


def path_instability(R: np.ndarray, T: np.ndarray, frame_ids: np.ndarray) -> float:
    """Sedaghat & Brox's camera-path instability: (max - median) / mean of consecutive steps.

    Steps between consecutive registered cameras are divided by their gap in source frames, so
    frame selection with a variable stride does not look like a jump.

    Args:
        R: (N, 3, 3), T: (N, 3) registered cameras in source-frame order; frame_ids: (N,).

    Returns:
        The instability (0 for a perfectly even path; NaN with fewer than 3 cameras).
    """
    if len(R) < 3:
        return float("nan")
    C = camera_centre(R, T)
    order = np.argsort(frame_ids)
    C, f = C[order], np.asarray(frame_ids)[order]
    steps = np.linalg.norm(np.diff(C, axis=0), axis=1) / np.maximum(np.diff(f), 1)
    mean = steps.mean()
    if mean <= 0:
        return float("inf")
    return float((steps.max() - np.median(steps)) / mean)


def frame_agreement(D: np.ndarray, K: np.ndarray, R: np.ndarray, T: np.ndarray, images: np.ndarray,
                    stride: int = 4, depth_tol: float = 0.03, depth_tol_abs: float = 0.01,
                    grey_tol: float = 20.0, min_points: int = 50) -> np.ndarray:
    """How well each frame agrees with the previous one at the given poses (RGBD, metres).

    The depth pixels of frame j (every ``stride``-th row and column) are moved into frame
    i = j - 1 with the relative pose g_i g_j^-1 and projected; a point agrees when frame i's depth
    there is within ``max(depth_tol_abs, depth_tol * depth)`` of the point's depth and its grey
    level within ``grey_tol`` of the point's own (after one gain between the two frames, the ratio
    of their median grey levels: auto exposure). The score is the agreeing fraction of the points
    that land in frame i on valid depth. A wrong pose misplaces every point by the same motion:
    depth alone hardly notices a camera sliding along a floor or a wall, the texture does. (Written
    here: Open3D's ``evaluate_registration`` scores point-to-point geometry only.)

    Args:
        D: (N, H, W) depth (0 = none), K: (3, 3), R: (N, 3, 3), T: (N, 3) world-to-camera poses
            of consecutive frames, images: (N, H, W, 3) uint8 RGB.

    Returns:
        (N - 1,) agreement in [0, 1] of frame j with frame j - 1; NaN where fewer than
        ``min_points`` points land on valid depth (no evidence).
    """
    import cv2

    D = np.asarray(D, np.float64)
    N, H, W = D.shape
    if np.shape(images)[:3] != (N, H, W) or np.shape(R) != (N, 3, 3) or np.shape(T) != (N, 3):
        raise ValueError(f"frame_agreement: expected D (N, H, W), images (N, H, W, 3), R (N, 3, 3), T (N, 3); "
                         f"got {D.shape}, {np.shape(images)}, {np.shape(R)}, {np.shape(T)}")
    grey = np.stack([cv2.cvtColor(np.ascontiguousarray(im), cv2.COLOR_RGB2GRAY) for im in images]).astype(np.float64)
    out = np.full(max(N - 1, 0), np.nan)
    for j in range(1, N):
        i = j - 1
        X = depth_to_points(D[j], K)[::stride, ::stride].reshape(-1, 3)
        gj = grey[j, ::stride, ::stride].reshape(-1)
        keep = X[:, 2] > 0
        X, gj = X[keep], gj[keep]
        Rr, Tr = relative_pose(R[j], T[j], R[i], T[i])
        Xi = transform_points(Rr, Tr, X)
        uv, z = project(K, Xi)
        front = z > 1e-6
        u = np.full(len(z), -1)
        v = np.full(len(z), -1)
        u[front] = np.round(uv[front, 0])
        v[front] = np.round(uv[front, 1])
        land = front & (u >= 0) & (u < W) & (v >= 0) & (v < H)
        d = D[i, v[land], u[land]]
        valid = d > 0
        if valid.sum() < min_points:
            continue
        zl, dl = z[land][valid], d[valid]
        gi_l, gj_l = grey[i, v[land][valid], u[land][valid]], gj[land][valid]
        # auto exposure: frame j's grey levels scaled to frame i's (ratio of their medians)
        gain = np.median(gi_l) / max(np.median(gj_l), 1.0)
        agree = (np.abs(zl - dl) < np.maximum(depth_tol_abs, depth_tol * dl)) & (
            np.abs(gi_l - gain * gj_l) < grey_tol)
        out[i] = float(agree.mean())
    return out


def path_radius(C: np.ndarray) -> float:
    """Median distance of camera centres (N, 3) from their centroid: the walk-around radius."""
    return float(np.median(np.linalg.norm(C - C.mean(0), axis=1)))


def compute_quality(n_input_frames: int, R, T, frame_ids, D_conf=None, points_per_image=None,
                    reprojection_error=None, n_models=None, agreement=None) -> dict:
    """Ground-truth-free quality figures of a reconstruction.

    Args:
        n_input_frames: frames given to the reconstruction.
        R: (N, 3, 3), T: (N, 3), frame_ids: (N,) the registered frames.
        D_conf: optional (N, H, W) depth confidence (0 = invalid).
        points_per_image: optional (N,) SfM 3D points seen by each registered image.
        reprojection_error: optional mean reprojection error in pixels.
        n_models: optional number of models SfM returned.
        agreement: optional (N - 1,) :func:`frame_agreement` of consecutive registered frames.
    """
    N = len(R)
    q = {
        "n_input_frames": int(n_input_frames),
        "n_registered": int(N),
        "registered_fraction": N / max(n_input_frames, 1),
        "path_instability": path_instability(R, T, frame_ids) if N else float("nan"),
    }
    if D_conf is not None and N:
        q["depth_coverage"] = float((np.asarray(D_conf) > 0).mean())
    if points_per_image is not None and N:
        q["points_per_image"] = float(np.mean(points_per_image))
    if reprojection_error is not None:
        q["reprojection_error_px"] = float(reprojection_error)
    if n_models is not None:
        q["n_models"] = int(n_models)
    if agreement is not None and np.isfinite(agreement).any():
        k = int(np.nanargmin(agreement))
        f = np.sort(np.asarray(frame_ids))
        q["min_frame_agreement"] = float(agreement[k])
        q["weakest_frames"] = f"{int(f[k])}-{int(f[k + 1])}"
    return q


def gate(q: dict, cfg: QualityConfig, failure: str | None = None) -> tuple[str, str]:
    """Decide ``("ok", "")`` or ``("excluded", reason)`` from quality figures.

    Every failed check is named in the reason, with the figure and the threshold.
    """
    if failure:
        return "excluded", failure
    reasons = []

    def check(bad: bool, text: str):
        if bad:
            reasons.append(text)

    n = q.get("n_registered", 0)
    check(n < cfg.min_frames, f"only {n} usable frames (< {cfg.min_frames})")
    rf = q.get("registered_fraction", 0.0)
    check(rf < cfg.min_registered_fraction,
          f"registered fraction {rf:.2f} < {cfg.min_registered_fraction}")
    pi = q.get("path_instability", float("nan"))
    check(not np.isfinite(pi) or pi > cfg.max_path_instability,
          f"camera path instability {pi:.2f} > {cfg.max_path_instability} (jumps between frames)")
    if "points_per_image" in q:
        ppi = q["points_per_image"]
        check(ppi < cfg.min_points_per_image,
              f"{ppi:.1f} 3D points per image < {cfg.min_points_per_image} (weak texture?)")
    if "reprojection_error_px" in q:
        e = q["reprojection_error_px"]
        check(e > cfg.max_reprojection_error_px,
              f"reprojection error {e:.2f} px > {cfg.max_reprojection_error_px}")
    if "min_frame_agreement" in q:
        a = q["min_frame_agreement"]
        check(a < cfg.min_frame_agreement,
              f"frames {q.get('weakest_frames', '?')} agree on only {a:.0%} of their depth and colour at the "
              f"tracked poses (< {cfg.min_frame_agreement:.0%}): the path breaks there")
    if "depth_coverage" in q:
        c = q["depth_coverage"]
        check(c < cfg.min_depth_coverage, f"depth coverage {c:.2f} < {cfg.min_depth_coverage}")
    return ("excluded", "; ".join(reasons)) if reasons else ("ok", "")


def errors_against_ground_truth(R, T, frame_ids, gt_R, gt_T, metric: bool, D=None, gt_depth=None,
                                gt_mask=None, view_depth: float | None = None) -> dict:
    """Errors of a reconstruction against ground truth after a Sim(3) (SfM) or rigid alignment.

    Args:
        R: (N, 3, 3), T: (N, 3) reconstructed cameras of source frames ``frame_ids`` (N,).
        gt_R: (M, 3, 3), gt_T: (M, 3) ground-truth cameras of all source frames (metres).
        metric: the reconstruction is metric (rigid fit) or up to scale (similarity fit).
        D: optional (N, H, W) reconstructed depth; gt_depth: (M, H, W) metres; gt_mask: (M, H, W)
            object masks (depth errors are measured on object pixels when given).
        view_depth: the reconstruction's typical depth (its units, e.g. the median of its depth
            maps): the alignment is then fitted on camera centres and on points one viewing
            distance along each camera axis. Default: the path radius (right for a walk-around,
            whose radius is the viewing distance; a room scan's short path is not: RedKitchen
            RGBD 2.4 deg with the 0.26 m radius vs 1.0 deg at its 1.7 m viewing distance).

    Returns:
        rot_err_med_deg, centre_err_med_rel (median centre error / GT path radius),
        centre_err_med (metres) and, with depth, depth_absrel_med and depth_valid_fraction.
    """
    idx = np.asarray(frame_ids)
    Rg, Tg = np.asarray(gt_R)[idx], np.asarray(gt_T)[idx]
    if len(idx) < 3:
        return {"rot_err_med_deg": float("nan"), "centre_err_med_rel": float("nan")}
    # centres + camera-axis points: on a short arc the centres alone leave the rotation loose
    use_view = view_depth is not None and np.isfinite(view_depth) and view_depth > 0
    al = align_poses_axes(R, T, Rg, Tg, with_scale=not metric, est_axis_length=view_depth if use_view else None)
    rot = np.rad2deg(geodesic_angle(al["R"], Rg))
    Cg = camera_centre(Rg, Tg)
    cerr = np.linalg.norm(camera_centre(al["R"], al["T"]) - Cg, axis=1)
    radius = path_radius(camera_centre(np.asarray(gt_R), np.asarray(gt_T)))
    out = {
        "rot_err_med_deg": float(np.median(rot)),
        "centre_err_med": float(np.median(cerr)),
        "centre_err_med_rel": float(np.median(cerr) / radius),
        "alignment_scale": float(al["s"]),
    }
    if D is not None and gt_depth is not None:
        Dg = np.asarray(gt_depth)[idx]
        region = Dg > 0 if gt_mask is None else np.asarray(gt_mask)[idx] & (Dg > 0)
        Dm = np.asarray(D) * al["s"]  # into metres
        valid = region & (Dm > 0) & np.isfinite(Dm)
        out["depth_valid_fraction"] = float(valid.sum() / max(region.sum(), 1))
        if valid.any():
            out["depth_absrel_med"] = float(np.median(np.abs(Dm[valid] - Dg[valid]) / Dg[valid]))
    return out
