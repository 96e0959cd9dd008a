"""VPNet (Tulsiani & Malik-style viewpoint network, the paper's baseline).

The trunk VpDR-Net uses (``ModelConfig.trunk``, so the comparison is about supervision and heads)
whose head predicts the rotation as three Euler angles, each a softmax over 24 equal bins, plus
a regressed translation T. Confidence = mean of the three max softmax values.

Euler conventions (:data:`ANGLES`; the first and last angles span [-pi, pi), the middle one
[-pi/2, pi/2]; each range is cut into ``n_bins`` equal bins):

- "camera": R itself, intrinsic z-y'-x'' (SciPy ``"ZYX"``). For cameras walking round an upright
  object the middle angle spans the whole [-90, 90] range, and turning the object by 180 deg about
  the vertical (a car's front/back confusion) changes all three angles at once: a network torn
  between the two answers picks each angle's bin from either and its arg-max rotation is neither.
- "viewpoint": Tulsiani & Malik's azimuth, elevation and in-plane rotation about the training
  cameras' common up direction: ``R = Rz(in-plane) Rx(elevation) Ry(azimuth) F`` with ``F`` =
  :func:`vpdr.geometry.level_camera` of the training poses (SciPy ``"ZXY"`` of ``R F^T``). The
  front/back confusion is then an azimuth change alone, and the gimbal lock sits at a camera looking
  straight down. Its periodic angles' bins are centred on 0 (an upright camera's in-plane angle is
  near 0, which the "camera" bins put on a bin edge).
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from scipy.spatial.transform import Rotation

from vpdr.geometry import VIEWPOINT_EULER, viewpoint_angles, viewpoint_rotation
from vpdr.models.backbone import Hypercolumn, build_trunk, normalize_intensity
from vpdr.models.config import ModelConfig
from vpdr.models.heads import pool_cells, vp_down_blocks

ANGLES = ("camera", "viewpoint")
EULER = {"camera": "ZYX", "viewpoint": VIEWPOINT_EULER}
RANGES = ((-math.pi, math.pi), (-math.pi / 2, math.pi / 2), (-math.pi, math.pi))


def matrix_to_bins(R: np.ndarray, n_bins: int = 24, frame: np.ndarray | None = None) -> np.ndarray:
    """Rotation matrices (N, 3, 3) to Euler-angle bin indices (N, 3) int64.

    ``frame``: None = the "camera" convention; else the (3, 3) ``F`` of the "viewpoint" one.
    """
    R = np.asarray(R, np.float64).reshape(-1, 3, 3)
    ang = Rotation.from_matrix(R).as_euler(EULER["camera"]) if frame is None else viewpoint_angles(R, frame)
    out = np.empty(ang.shape, np.int64)
    for k, (lo, hi) in enumerate(RANGES):
        if frame is not None and k != 1:  # periodic angle, bins centred on 0 (as Pascal3D's azimuth bins)
            out[:, k] = np.floor(ang[:, k] / (2 * math.pi) * n_bins + 0.5).astype(np.int64) % n_bins
        else:
            out[:, k] = np.clip(np.floor((ang[:, k] - lo) / (hi - lo) * n_bins), 0, n_bins - 1)
    return out


def bins_to_matrix(bins: np.ndarray, n_bins: int = 24, frame: np.ndarray | None = None) -> np.ndarray:
    """Euler-angle bin indices (N, 3) to rotation matrices (N, 3, 3) at the bin centres (``frame``:
    as :func:`matrix_to_bins`)."""
    bins = np.asarray(bins)
    ang = np.empty(bins.shape, np.float64)
    for k, (lo, hi) in enumerate(RANGES):
        ang[:, k] = lo + (bins[:, k] + 0.5) * (hi - lo) / n_bins
        if frame is not None and k != 1:
            ang[:, k] = bins[:, k] * 2 * math.pi / n_bins
    if frame is None:
        return Rotation.from_euler(EULER["camera"], ang).as_matrix()
    return viewpoint_rotation(ang, frame)


HEADS = ("linear", "phi_vp")
"""VPNet's head on the trunk: "linear" = the stride-16 output (``res4``) pooled to ``vp_pool`` x
``vp_pool`` cells, then one linear layer (a classifier replaced by a viewpoint layer, as in the paper's
fine-tuned ResNet-50); "phi_vp" = VpDR-Net's own hypercolumn and Phi_vp blocks, then the same linear
layer, so that with a frozen trunk both networks train the same layers and differ in supervision and
output alone."""


class VPNet(nn.Module):
    """``forward(image (B,3,H,W) in [0,1]) -> {logits (B,3,n_bins), T (B,3)}``.

    ``head`` (one of :data:`HEADS`): what sits between the trunk and the output layer. Both pool
    their last map to ``config.vp_pool`` x ``config.vp_pool`` cells (1 = global pooling) like VpDR-Net's
    Phi_vp, so the heads see the same layout of the crop. ``load_pretrained=False``: as in
    :class:`vpdr.models.VpDRNet` (skip the ImageNet weights when a checkpoint follows).
    """

    def __init__(self, config: ModelConfig | None = None, n_bins: int = 24, load_pretrained: bool = True,
                 head: str = "linear", frame: np.ndarray | None = None):
        """``frame``: None = the "camera" Euler convention, else the "viewpoint" one's (3, 3) ``F``
        (see the module docstring; the training poses' :func:`vpdr.geometry.level_camera`)."""
        super().__init__()
        if head not in HEADS:
            raise ValueError(f"VPNet: head must be one of {HEADS}, got {head!r}")
        self.config = config = config or ModelConfig()
        self.n_bins, self.head_type = n_bins, head
        self.frame = None if frame is None else np.asarray(frame, np.float64).reshape(3, 3)
        self.trunk = build_trunk(config, load_pretrained)
        self.pool = config.vp_pool
        if head == "phi_vp":
            self.hypercolumn = Hypercolumn(self.trunk.channels, config.hc_channels, config.hc_hw)
            self.blocks = vp_down_blocks(config)
            width = config.vp_channels[-1]
        else:
            width = self.trunk.channels[-1]
        self.head = nn.Linear(width * self.pool**2, 3 * n_bins + 3)
        mean, std = config.input_normalization
        self.register_buffer("mean", torch.tensor(mean).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(std).view(1, 3, 1, 1), persistent=False)

    def forward(self, image: torch.Tensor) -> dict[str, torch.Tensor]:
        x = normalize_intensity(image) if self.config.normalize_intensity else image  # as VpDRNet
        x = (x - self.mean) / self.std if self.config.normalize_input else x
        f = self.trunk(x)
        f = self.blocks(self.hypercolumn(f)) if self.head_type == "phi_vp" else f["res4"]
        y = self.head(pool_cells(f, self.pool))
        return {"logits": y[:, : 3 * self.n_bins].view(-1, 3, self.n_bins), "T": y[:, 3 * self.n_bins:]}

    @torch.no_grad()
    def decode(self, out: dict) -> dict[str, np.ndarray]:
        """Predicted R (B,3,3) at the arg-max bins, T (B,3), confidence (B,)."""
        p = out["logits"].softmax(-1)
        conf, idx = p.max(-1)
        return {"R": bins_to_matrix(idx.cpu().numpy(), self.n_bins, self.frame), "T": out["T"].cpu().numpy(),
                "confidence": conf.mean(-1).cpu().numpy()}


def vpnet_loss(out: dict, R: torch.Tensor, T: torch.Tensor, weight_T: float = 1.0,
               frame: np.ndarray | None = None) -> dict[str, torch.Tensor]:
    """Cross-entropy on the three angle bins + L2 on T (absolute supervision).

    Args:
        out: :meth:`VPNet.forward` outputs; R: (B, 3, 3) and T: (B, 3) target absolute poses;
        frame: the network's Euler convention (:attr:`VPNet.frame`).
    """
    n_bins = out["logits"].shape[-1]
    bins = torch.from_numpy(matrix_to_bins(R.detach().cpu().numpy(), n_bins, frame)).to(out["logits"].device)
    ce = F.cross_entropy(out["logits"].reshape(-1, n_bins), bins.reshape(-1))
    lt = (out["T"] - T).norm(dim=-1).mean()
    return {"loss_bins": ce, "loss_T": weight_T * lt}
