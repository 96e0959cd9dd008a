"""Quality gate of a reconstructed sequence: figures that need no ground truth, a pass/exclude
decision with a stated reason, and (synthetic data) errors against the ground truth.

The ground-truth-free checks are the ones that caught every garbage COLMAP model on these
machines (FACTS.md): the camera-path instability of Sedaghat & Brox -- (max - median) / mean of
consecutive camera steps -- and the number of 3D points per registered image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vpdr.geometry import align_poses_axes, camera_centre, geodesic_angle


@dataclass
class QualityConfig:
    """Thresholds below which a sequence is excluded from training."""

    min_registered_fraction: float = 0.8  # registered / input frames
    max_reprojection_error_px: float = 2.0  # mean SfM reprojection error
    max_path_instability: float = 0.5  # (max - median) / mean of per-source-frame camera steps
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


def path_radius(C: np.ndarray) -> float:
    """Median distance of camera centres (N, 3) from their centroid: the walk-around radius."""
    return float(np.median(np.linalg.norm(C - C.mean(0), axis=1)))


def compute_quality(n_input_frames: int, R, T, frame_ids, D_conf=None, points_per_image=None,
                    reprojection_error=None, n_models=None) -> dict:
    """Ground-truth-free quality figures of a reconstruction.

    Args:
        n_input_frames: frames given to the reconstruction.
        R: (N, 3, 3), T: (N, 3), frame_ids: (N,) the registered frames.
        D_conf: optional (N, H, W) depth confidence (0 = invalid).
        points_per_image: optional (N,) SfM 3D points seen by each registered image.
        reprojection_error: optional mean reprojection error in pixels.
        n_models: optional number of models SfM returned.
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
    if "depth_coverage" in q:
        c = q["depth_coverage"]
        check(c < cfg.min_depth_coverage, f"depth coverage {c:.2f} < {cfg.min_depth_coverage}")
    return ("excluded", "; ".join(reasons)) if reasons else ("ok", "")


def errors_against_ground_truth(R, T, frame_ids, gt_R, gt_T, metric: bool, D=None, gt_depth=None,
                                gt_mask=None) -> dict:
    """Errors of a reconstruction against ground truth after a Sim(3) (SfM) or rigid alignment.

    Args:
        R: (N, 3, 3), T: (N, 3) reconstructed cameras of source frames ``frame_ids`` (N,).
        gt_R: (M, 3, 3), gt_T: (M, 3) ground-truth cameras of all source frames (metres).
        metric: the reconstruction is metric (rigid fit) or up to scale (similarity fit).
        D: optional (N, H, W) reconstructed depth; gt_depth: (M, H, W) metres; gt_mask: (M, H, W)
            object masks (depth errors are measured on object pixels when given).

    Returns:
        rot_err_med_deg, centre_err_med_rel (median centre error / GT path radius),
        centre_err_med (metres) and, with depth, depth_absrel_med and depth_valid_fraction.
    """
    idx = np.asarray(frame_ids)
    Rg, Tg = np.asarray(gt_R)[idx], np.asarray(gt_T)[idx]
    if len(idx) < 3:
        return {"rot_err_med_deg": float("nan"), "centre_err_med_rel": float("nan")}
    # centres + camera-axis points: on a short arc the centres alone leave the rotation loose
    al = align_poses_axes(R, T, Rg, Tg, with_scale=not metric)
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
