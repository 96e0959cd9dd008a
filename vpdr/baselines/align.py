"""Sedaghat & Brox-style 3D alignment of sequences (the "VPNet + aligned" baseline's labels).

Each sequence's fused cloud is registered to a reference cloud (the first training sequence's):
clouds are centred and, for SfM data, scaled to unit RMS radius; then Open3D's FPFH + RANSAC
global registration and point-to-plane ICP give the rigid part. Sedaghat & Brox search over all
pairs of sequences; one reference is the simpler variant of the same idea (said here because it
is a choice).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d

reg = o3d.pipelines.registration


@dataclass
class AlignConfig:
    """Options of the cloud alignment; lengths are fractions of the normalized cloud radius."""

    voxel: float = 0.05  # voxel size of the downsampled clouds (x RMS radius)
    ransac_iterations: int = 100000  # RANSAC iterations of the global registration
    ransac_confidence: float = 0.999  # RANSAC confidence
    icp_distance: float = 0.1  # ICP correspondence distance (x RMS radius)
    seed: int = 0  # Open3D's RANSAC seed


def _normalize(P: np.ndarray, scale: bool):
    c = P.mean(0)
    a = 1.0 / np.sqrt(((P - c) ** 2).sum(1).mean()) if scale else 1.0
    return c, a, (P - c) * a


def _features(P: np.ndarray, voxel: float):
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(P)).voxel_down_sample(voxel)
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel, max_nn=30))
    f = reg.compute_fpfh_feature(pcd, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100))
    return pcd, f


def align_clouds(clouds: list[np.ndarray], metric: bool, cfg: AlignConfig | None = None) -> list[dict]:
    """Similarity of each cloud's frame to the reference (first) cloud's frame.

    Returns:
        per cloud: ``s``, ``R`` (3, 3), ``t`` (3,) with ``x_ref ~ s R x + t``, and ``fitness``.
    """
    cfg = cfg or AlignConfig()
    o3d.utility.random.seed(cfg.seed)
    c0, a0, n0 = _normalize(clouds[0], not metric)
    # metric clouds keep metres; the voxel is relative to the reference's radius
    r0 = np.sqrt((n0 ** 2).sum(1).mean())
    voxel = cfg.voxel * r0
    ref, fref = _features(n0, voxel)
    out = []
    for P in clouds:
        c, a, n = _normalize(P, not metric)
        src, fsrc = _features(n, voxel)
        g = reg.registration_ransac_based_on_feature_matching(
            src, ref, fsrc, fref, True, 1.5 * voxel, reg.TransformationEstimationPointToPoint(False), 3,
            [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(1.5 * voxel)],
            reg.RANSACConvergenceCriteria(cfg.ransac_iterations, cfg.ransac_confidence))
        icp = reg.registration_icp(src, ref, cfg.icp_distance * r0, g.transformation,
                                   reg.TransformationEstimationPointToPlane())
        M = icp.transformation
        R, t = M[:3, :3], M[:3, 3]
        # x_ref = (R a (x - c) + t) / a0 + c0
        out.append({"s": a / a0, "R": R, "t": (t - a * R @ c) / a0 + c0, "fitness": float(icp.fitness)})
    return out
