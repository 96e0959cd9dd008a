"""The paper's metrics (section 5, supplementary B), each a pure function on arrays.

- :mod:`vpdr.metrics.pose`: e_R, e_C after the global similarity T_G, e_R^rel, e_T^rel, AP;
- :mod:`vpdr.metrics.pointcloud`: VIoU, D_pcl, the SfM scale zeta;
- :mod:`vpdr.metrics.depth`: cumulative RMS depth error curves.
"""

from vpdr.metrics.depth import cumulative_rms
from vpdr.metrics.pointcloud import d_pcl, viou, zeta_scale
from vpdr.metrics.pose import (
    GlobalSimilarity,
    absolute_pose_errors,
    adjust_poses,
    average_precision,
    fit_global_similarity,
    relative_pose_errors,
)

__all__ = [
    "GlobalSimilarity",
    "absolute_pose_errors",
    "adjust_poses",
    "average_precision",
    "cumulative_rms",
    "d_pcl",
    "fit_global_similarity",
    "relative_pose_errors",
    "viou",
    "zeta_scale",
]
