"""VpDR-Net losses (paper secs. 3.2-3.4, supp. A.1). Each returns a dict (nerfstudio style):
``loss_*`` scalars for the trainer to weight and sum, plus per-sample terms for logging."""

from vpdr.losses.depth import ScaleTracker, berhu_loss, depth_nll
from vpdr.losses.pointcloud import (
    chamfer_distance,
    completed_cloud,
    delta_loss,
    nearest_index,
    pointcloud_loss,
    sequence_to_global,
    support_fit_loss,
)
from vpdr.losses.viewpoint import (
    gaussian_translation_nll,
    laplace_rotation_nll,
    pair_scale,
    rotation_loss,
    translation_loss,
    viewpoint_loss,
)

__all__ = [
    "ScaleTracker",
    "berhu_loss",
    "chamfer_distance",
    "completed_cloud",
    "delta_loss",
    "depth_nll",
    "gaussian_translation_nll",
    "laplace_rotation_nll",
    "nearest_index",
    "pair_scale",
    "pointcloud_loss",
    "rotation_loss",
    "sequence_to_global",
    "support_fit_loss",
    "translation_loss",
    "viewpoint_loss",
]
