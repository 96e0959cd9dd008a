"""Point-cloud metrics: VIoU on a 30^3 grid, D_pcl (Rock et al.), the SfM scale zeta.

Nearest neighbours use SciPy's cKDTree (never an N x M distance matrix).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def _check(name, P):
    P = np.asarray(P, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) == 0:
        raise ValueError(f"{name}: expected a non-empty (N, 3) point cloud, got {P.shape}")
    return P


def zeta_scale(C, C_hat) -> float:
    """``zeta = mu_C^T mu_Chat / mu_Chat^T mu_Chat``: the scale aligning the centroids (supp. B.4).

    Both clouds are in the test camera's frame, so the centroids are away from the origin.
    """
    mu, mu_hat = _check("C", C).mean(0), _check("C_hat", C_hat).mean(0)
    return float(mu @ mu_hat / (mu_hat @ mu_hat))


def d_pcl(C, C_hat, normalize: bool = True) -> float:
    """Two-way mean nearest-neighbour distance (Rock et al.; supp. B.4).

    ``D = mean_{c in C} min ||c_hat - c|| + mean_{c_hat in C_hat} min ||c_hat - c||``.

    Args:
        C: (N, 3) ground-truth cloud; C_hat: (M, 3) prediction, same frame and units.
        normalize: divide by the diagonal of C's bounding box, so that values compare across
            categories and across SfM units (the paper's "normalized" distance).
    """
    C, C_hat = _check("C", C), _check("C_hat", C_hat)
    d1, _ = cKDTree(C_hat).query(C, k=1)
    d2, _ = cKDTree(C).query(C_hat, k=1)
    d = float(d1.mean() + d2.mean())
    if normalize:
        d /= float(np.linalg.norm(C.max(0) - C.min(0)))
    return d


def viou(C, C_hat, resolution: int = 30) -> float:
    """Voxel IoU on a ``resolution^3`` grid spanning C's bounding box (supp. B.4).

    A voxel is occupied by a cloud when at least one of its points falls in it. Predicted
    points outside C's bounding box occupy no grid voxel (the grid is defined by C, as in the
    paper); they lower the IoU only by the ground-truth voxels they failed to cover.
    """
    C, C_hat = _check("C", C), _check("C_hat", C_hat)
    lo, hi = C.min(0), C.max(0)
    size = np.maximum(hi - lo, 1e-12) / resolution

    def occupancy(P):
        idx = np.floor((P - lo) / size).astype(np.int64)
        idx = np.minimum(idx, resolution - 1)  # points on the max face belong to the last voxel
        inside = np.all((P >= lo) & (P <= hi), axis=1)
        idx = idx[inside]
        return set(map(tuple, np.unique(idx, axis=0)))

    a, b = occupancy(C), occupancy(C_hat)
    union = len(a | b)
    return len(a & b) / union if union else 0.0
