"""VPNet (Tulsiani & Malik-style viewpoint network, the paper's baseline).

The trunk VpDR-Net uses (``ModelConfig.trunk``, so the comparison is about supervision and heads)
whose head predicts the rotation as three Euler angles, each a softmax over 24 equal bins, plus
a regressed translation T. Confidence = mean of the three max softmax values.

Euler convention: intrinsic z-y'-x'' (SciPy ``"ZYX"``): the first and last angles span
[-pi, pi), the middle one [-pi/2, pi/2]; each range is cut into ``n_bins`` equal bins.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from scipy.spatial.transform import Rotation

from vpdr.models.backbone import build_trunk, normalize_intensity
from vpdr.models.config import ModelConfig

EULER = "ZYX"
RANGES = ((-math.pi, math.pi), (-math.pi / 2, math.pi / 2), (-math.pi, math.pi))


def matrix_to_bins(R: np.ndarray, n_bins: int = 24) -> np.ndarray:
    """Rotation matrices (N, 3, 3) to Euler-angle bin indices (N, 3) int64."""
    ang = Rotation.from_matrix(np.asarray(R, np.float64).reshape(-1, 3, 3)).as_euler(EULER)
    out = np.empty(ang.shape, np.int64)
    for k, (lo, hi) in enumerate(RANGES):
        out[:, k] = np.clip(np.floor((ang[:, k] - lo) / (hi - lo) * n_bins), 0, n_bins - 1)
    return out


def bins_to_matrix(bins: np.ndarray, n_bins: int = 24) -> np.ndarray:
    """Euler-angle bin indices (N, 3) to rotation matrices (N, 3, 3) at the bin centres."""
    bins = np.asarray(bins)
    ang = np.empty(bins.shape, np.float64)
    for k, (lo, hi) in enumerate(RANGES):
        ang[:, k] = lo + (bins[:, k] + 0.5) * (hi - lo) / n_bins
    return Rotation.from_euler(EULER, ang).as_matrix()


class VPNet(nn.Module):
    """``forward(image (B,3,H,W) in [0,1]) -> {logits (B,3,n_bins), T (B,3)}``.

    The head reads the trunk's stride-16 output (``res4``), average-pooled to ``config.vp_pool`` x
    ``config.vp_pool`` cells (1 = global pooling) like VpDR-Net's Phi_vp, so the two heads see the same
    layout of the crop. ``load_pretrained=False``: as in :class:`vpdr.models.VpDRNet` (skip the ImageNet
    weights when a checkpoint follows).
    """

    def __init__(self, config: ModelConfig | None = None, n_bins: int = 24, load_pretrained: bool = True):
        super().__init__()
        self.config = config = config or ModelConfig()
        self.n_bins = n_bins
        self.trunk = build_trunk(config, load_pretrained)
        self.pool = config.vp_pool
        self.head = nn.Linear(self.trunk.channels[-1] * self.pool**2, 3 * n_bins + 3)
        mean, std = config.input_normalization
        self.register_buffer("mean", torch.tensor(mean).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(std).view(1, 3, 1, 1), persistent=False)

    def forward(self, image: torch.Tensor) -> dict[str, torch.Tensor]:
        x = normalize_intensity(image) if self.config.normalize_intensity else image  # as VpDRNet
        x = (x - self.mean) / self.std if self.config.normalize_input else x
        f = self.trunk(x)["res4"]
        # as ViewpointHead: the mean keeps the 1-cell arithmetic of earlier checkpoints bit for bit
        f = f.mean(dim=(2, 3)) if self.pool == 1 else F.adaptive_avg_pool2d(f, self.pool).flatten(1)
        y = self.head(f)
        return {"logits": y[:, : 3 * self.n_bins].view(-1, 3, self.n_bins), "T": y[:, 3 * self.n_bins:]}

    @torch.no_grad()
    def decode(self, out: dict) -> dict[str, np.ndarray]:
        """Predicted R (B,3,3) at the arg-max bins, T (B,3), confidence (B,)."""
        p = out["logits"].softmax(-1)
        conf, idx = p.max(-1)
        return {"R": bins_to_matrix(idx.cpu().numpy(), self.n_bins), "T": out["T"].cpu().numpy(),
                "confidence": conf.mean(-1).cpu().numpy()}


def vpnet_loss(out: dict, R: torch.Tensor, T: torch.Tensor, weight_T: float = 1.0) -> dict[str, torch.Tensor]:
    """Cross-entropy on the three angle bins + L2 on T (absolute supervision).

    Args:
        out: :meth:`VPNet.forward` outputs; R: (B, 3, 3) and T: (B, 3) target absolute poses.
    """
    n_bins = out["logits"].shape[-1]
    bins = torch.from_numpy(matrix_to_bins(R.detach().cpu().numpy(), n_bins)).to(out["logits"].device)
    ce = F.cross_entropy(out["logits"].reshape(-1, n_bins), bins.reshape(-1))
    lt = (out["T"] - T).norm(dim=-1).mean()
    return {"loss_bins": ce, "loss_T": weight_T * lt}
