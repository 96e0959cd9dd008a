"""Geometry-aware data augmentation (paper sec. 4): new training views by depth-image-based rendering.

- :class:`AugmentConfig`: when to augment, the perturbation ranges and the splatting options;
- :func:`sample_perturbation`: a random camera motion ``(dR, dT)`` with a forward bias,
  ``p_new = dR p_cam + dT`` (so ``g* = (dR, dT) o g``);
- :func:`warp`: forward-warp image and depth with z-buffered splatting, marking holes;
- :func:`augment_batch`: the whole step on a training batch (new image, depth, pose, hole mask);
- :func:`align_depth_scale`: bring a predicted depth (network units) to the unit of the poses.

Torch only, batched, CPU or GPU.
"""

from vpdr.augment.batch import align_depth_scale, augment_batch
from vpdr.augment.config import AugmentConfig
from vpdr.augment.perturb import sample_perturbation, scene_centre_depth
from vpdr.augment.warp import warp

__all__ = [
    "AugmentConfig",
    "align_depth_scale",
    "augment_batch",
    "sample_perturbation",
    "scene_centre_depth",
    "warp",
]
