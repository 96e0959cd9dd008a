"""VpDR-Net: one network predicting absolute viewpoint, depth and a completed point cloud.

``VpDRNet.forward`` runs the trunk, the HC, Phi_vp and (unless the NoDepth ablation) Phi_depth;
``VpDRNet.complete_pointcloud`` runs Phi_pcl on the predicted depth with the leave-out sampling. The
two are separate because they are trained in separate stages (stage 1: Phi_vp + Phi_depth, stage 2:
Phi_pcl) and Phi_pcl needs the intrinsics K.
"""

from __future__ import annotations

import logging

import torch
from torch import nn

from vpdr.geometry import depth_to_points, invert_pose, transform_points
from vpdr.geometry.camera import pixel_grid
from vpdr.models.backbone import Hypercolumn, build_trunk, normalize_intensity
from vpdr.models.config import ModelConfig
from vpdr.models.heads import DepthHead, ViewpointHead
from vpdr.models.pointnet import PointCloudHead, sample_at_pixels

log = logging.getLogger(__name__)


class VpDRNet(nn.Module):
    """The full network (supplementary A.2). See :class:`vpdr.models.ModelConfig` for sizes.

    ``forward(image, K=None, n_points=None, generator=None) -> dict``:

    - ``image``: (B, 3, H, W) float RGB in [0, 1] (normalized inside with the trunk's statistics,
      ``config.input_normalization``, when ``config.normalize_input``; pass images already normalized
      that way with ``normalize_input=False``; divided by its intensity first when
      ``config.normalize_intensity``), H, W = config.height, width.
    - returns ``R`` (B, 3, 3), ``T`` (B, 3) the predicted world-to-camera pose in the global frame
      (network units), ``sigma_R`` (B,), ``sigma_T`` (B,), ``rot_raw`` (B, 6|4), ``hc``
      (B, C_hc, h, w) the hypercolumn, and with the depth branch ``depth`` (B, H, W) z-depth in network
      units and ``sigma_depth`` (B, H, W) its Laplace scale.
    - if ``K`` (B, 3, 3) is given and the network has Phi_pcl, the outputs of
      :meth:`complete_pointcloud` are added.

    R_hat is predicted in the continuous 6D parametrization of Zhou et al. (2019) by default
    (``config.rotation``; the reasons are in :mod:`vpdr.models.heads`).

    ``load_pretrained=False`` skips reading the trunk's ImageNet weights (``config.trunk_pretrained``)
    when a checkpoint is loaded into the network right after (:func:`vpdr.train.load_model`).
    """

    def __init__(self, config: ModelConfig | None = None, load_pretrained: bool = True):
        super().__init__()
        self.config = config = config or ModelConfig()
        self.trunk = build_trunk(config, load_pretrained)
        self.hypercolumn = Hypercolumn(self.trunk.channels, config.hc_channels, config.hc_hw)
        self.vp = ViewpointHead(config)
        self.depth = DepthHead(config) if config.depth_branch else None
        self.pcl = PointCloudHead(config) if (config.pcl_branch and config.depth_branch) else None
        if config.pcl_branch and not config.depth_branch:
            log.info("depth_branch=False: Phi_pcl is not built (it needs the predicted depth)")
        mean, std = config.input_normalization
        self.register_buffer("mean", torch.tensor(mean).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(std).view(1, 3, 1, 1), persistent=False)

    def forward(self, image: torch.Tensor, K: torch.Tensor | None = None, n_points: int | None = None,
                generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        c = self.config
        if image.ndim != 4 or tuple(image.shape[1:]) != (3, c.height, c.width):
            raise ValueError(f"VpDRNet: expected image (B, 3, {c.height}, {c.width}), "
                             f"got {tuple(image.shape)}")
        x = normalize_intensity(image) if c.normalize_intensity else image
        x = (x - self.mean) / self.std if c.normalize_input else x
        hc = self.hypercolumn(self.trunk(x))
        out = {"hc": hc, **self.vp(hc)}
        if self.depth is not None:
            out.update(self.depth(hc))
        if K is not None and self.pcl is not None:
            out.update(self.complete_pointcloud(out, K, n_points=n_points, generator=generator))
        return out

    def init_support_bias(self, points: torch.Tensor) -> None:
        """Initialize Phi_pcl's support-point bias with an average category cloud (M, 3)."""
        if self.pcl is None:
            raise ValueError("init_support_bias: this network has no Phi_pcl (pcl_branch/depth_branch off)")
        self.pcl.init_support_bias(points)

    def draw_point_count(self, generator: torch.Generator | None = None) -> int:
        """Leave-out count: uniform in ``config.pcl_points_train`` when training, else ``pcl_points_test``."""
        if not self.training:
            return self.config.pcl_points_test
        lo, hi = self.config.pcl_points_train
        return int(torch.randint(lo, hi + 1, (1,), generator=generator))

    def complete_pointcloud(self, outputs: dict[str, torch.Tensor], K: torch.Tensor,
                            n_points: int | None = None,
                            generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        """Phi_pcl on the predicted depth, with the leave-out sampling of sec. 3.4.

        Every pixel is back-projected with K (``p = depth * K^-1 (u, v, 1)``) and moved to the global
        frame, ``p^G = R_hat^T (p - T_hat)``; n pixels are drawn without replacement (with it only
        if n > H W) with probability proportional to the depth confidence 1 / sigma_depth, so
        uncertain (e.g. background) pixels are mostly left out.

        Args:
            outputs: :meth:`forward`'s dict (needs ``depth``, ``sigma_depth``, ``R``, ``T``, ``hc``).
            K: (B, 3, 3) intrinsics of the network's input image (OpenCV pixel centres).
            n_points: number of input points; None = :meth:`draw_point_count`.
            generator: torch generator for the count and the sampling (reproducible leave-out).

        Returns:
            dict with ``S`` (B, M, 3) support points and ``delta`` (B, M) occupancy masses in the
            global frame and network units, ``delta_logits`` (B, M), ``P_global`` (B, n, 3) the input
            points, ``uv`` (B, n, 2) their pixels, ``pixel_index`` (B, n) their flat pixel indices.
        """
        if self.pcl is None:
            raise ValueError("complete_pointcloud: this network has no Phi_pcl (pcl_branch/depth_branch off)")
        depth, sigma = outputs["depth"], outputs["sigma_depth"]
        B, H, W = depth.shape
        if tuple(K.shape) != (B, 3, 3):
            raise ValueError(f"complete_pointcloud: expected K ({B}, 3, 3), got {tuple(K.shape)}")
        R, T, hc = outputs["R"], outputs["T"], outputs["hc"]
        if self.config.pcl_detach_inputs:
            depth, sigma, R, T, hc = (t.detach() for t in (depth, sigma, R, T, hc))
        n = self.draw_point_count(generator) if n_points is None else int(n_points)
        if n < 1:
            raise ValueError(f"complete_pointcloud: n_points must be >= 1, got {n}")
        weights = (1.0 / sigma).reshape(B, H * W).detach()
        idx = torch.multinomial(weights, n, replacement=n > H * W, generator=generator)  # (B, n)
        pts = depth_to_points(depth, K.to(depth.dtype)).reshape(B, H * W, 3)
        pts = torch.gather(pts, 1, idx[..., None].expand(B, n, 3))
        R_inv, T_inv = invert_pose(R, T)
        p_global = transform_points(R_inv, T_inv, pts)
        uv = pixel_grid(H, W, like=depth).reshape(H * W, 2)[idx]  # (B, n, 2)
        appearance = sample_at_pixels(hc, uv, (H, W))
        out = self.pcl(p_global, appearance)
        return {**out, "P_global": p_global, "uv": uv, "pixel_index": idx}


def count_parameters(module: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)
