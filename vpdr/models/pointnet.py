"""Phi_pcl, the point-cloud completion network (paper sec. 3.4, supplementary A.2).

``(S_hat, delta_hat) = MLP_2(pool_i MLP_1(p_i, a_i))`` where p_i are points of the predicted depth map
back-projected with K and moved to the global frame with the predicted pose (P^G = g_hat^-1 P_hat),
and a_i is the HC feature column at p_i's pixel, sampled bilinearly.

Choices the paper leaves open, and ours:

- Pooling: max and *mean* stacked (the paper says "max and sum"). The leave-out draws between 10^3
  and 10^4 points per image during training, so a sum would change magnitude 10x with the point
  count; the mean is the sum divided by the count and does not.
- Occupancy masses: softmax over the M support points. The targets delta_m are fractions of the GT
  cloud and sum to 1, so the softmax's simplex is exactly their range; a softplus would have to learn
  the normalization. Consequence: a uniform mass is 1/M, so the threshold tau of the completed cloud
  is in those units (e.g. tau = 0.5 / M keeps points at least half as occupied as average).
- The last layer's bias for S_hat is the average category cloud (:meth:`PointCloudHead.init_support_bias`)
  and its weight starts small, so training starts from the mean shape and learns offsets.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from vpdr.models.config import ModelConfig


def sample_at_pixels(features: torch.Tensor, uv: torch.Tensor, image_size: tuple[int, int]) -> torch.Tensor:
    """Bilinearly sample a feature map at image pixel coordinates (differentiable).

    The feature map covers the whole image at any resolution; pixel centres follow OpenCV (centre of
    pixel (u, v) at (u, v)), so pixel u sits at normalized x = (2u + 1) / W - 1 with
    ``align_corners=False`` (the convention of the bilinear resizes that built the HC). Pixels
    within half a feature cell of the border lie outside the outermost feature centres; they read
    the border features (``padding_mode="border"``) rather than a blend with zeros.

    Args:
        features: (B, C, h, w) map over the image.
        uv: (B, N, 2) pixel coordinates (u = column, v = row) in the input image.
        image_size: (H, W) of the input image.

    Returns:
        (B, N, C) feature vectors.
    """
    if features.ndim != 4 or uv.ndim != 3 or uv.shape[-1] != 2 or uv.shape[0] != features.shape[0]:
        raise ValueError(f"sample_at_pixels: expected features (B, C, h, w) and uv (B, N, 2), got "
                         f"{tuple(features.shape)} and {tuple(uv.shape)}")
    H, W = image_size
    scale = uv.new_tensor([2.0 / W, 2.0 / H])
    grid = (uv + 0.5) * scale - 1.0
    out = F.grid_sample(features, grid[:, None], mode="bilinear", padding_mode="border", align_corners=False)
    return out[:, :, 0].transpose(1, 2)


class ResidualFC(nn.Module):
    """Fully connected residual block ``x + W2 lrelu(W1 lrelu(x))`` (pre-activation, leak 0.2).

    Shapes: (..., width) -> (..., width).
    """

    def __init__(self, width: int, leak: float):
        super().__init__()
        self.fc1 = nn.Linear(width, width)
        self.fc2 = nn.Linear(width, width)
        self.leak = leak

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.fc1(F.leaky_relu(x, self.leak))
        return x + self.fc2(F.leaky_relu(h, self.leak))


class PointCloudHead(nn.Module):
    """Phi_pcl: per-point residual MLP_1, max+mean pooling, residual MLP_2, support points and masses.

    Input: points (B, n, 3) in the global frame (network units) and their appearance (B, n, C_hc),
    with an optional (B, n) bool mask of valid points. Output dict: ``S`` (B, M, 3) support points,
    ``delta`` (B, M) occupancy masses (softmax: >= 0, sum 1), ``delta_logits`` (B, M).
    """

    def __init__(self, config: ModelConfig):
        super().__init__()
        w, leak = config.pcl_width, config.pcl_leak
        self.leak = leak
        self.M = config.n_support
        self.inp = nn.Linear(3 + config.hc_channels, w)
        self.mlp1 = nn.Sequential(*[ResidualFC(w, leak) for _ in range(config.pcl_blocks[0])])
        self.mid = nn.Linear(2 * w, w)
        self.mlp2 = nn.Sequential(*[ResidualFC(w, leak) for _ in range(config.pcl_blocks[1])])
        self.support = nn.Linear(w, 3 * self.M)
        self.mass = nn.Linear(w, self.M)
        with torch.no_grad():
            nn.init.normal_(self.support.weight, std=1e-3)
            self.support.bias.zero_()
            self.mass.weight.mul_(0.1)
            self.mass.bias.zero_()  # uniform masses 1/M at init

    def init_support_bias(self, points: torch.Tensor) -> None:
        """Set the support-point bias to an average category cloud (stage 2's initialization).

        Args:
            points: (M, 3) points in the global frame and network units (e.g. sampled from the GT
                clouds of the training sequences after alignment), M = ``config.n_support``.
        """
        if tuple(points.shape) != (self.M, 3):
            raise ValueError(f"init_support_bias: expected ({self.M}, 3) points, got {tuple(points.shape)}")
        with torch.no_grad():
            self.support.bias.copy_(points.reshape(-1).to(self.support.bias))

    def forward(self, points: torch.Tensor, appearance: torch.Tensor,
                mask: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        if points.ndim != 3 or points.shape[-1] != 3 or appearance.shape[:2] != points.shape[:2]:
            raise ValueError(f"PointCloudHead: expected points (B, n, 3) and appearance (B, n, C), got "
                             f"{tuple(points.shape)} and {tuple(appearance.shape)}")
        h = self.mlp1(self.inp(torch.cat([points, appearance], dim=-1)))
        h = F.leaky_relu(h, self.leak)
        if mask is None:
            pooled = torch.cat([h.amax(dim=1), h.mean(dim=1)], dim=-1)
        else:
            m = mask[..., None].to(h.dtype)
            hmax = h.masked_fill(~mask[..., None], float("-inf")).amax(dim=1)
            hmean = (h * m).sum(dim=1) / m.sum(dim=1).clamp_min(1.0)
            pooled = torch.cat([hmax, hmean], dim=-1)
        g = F.leaky_relu(self.mlp2(self.mid(pooled)), self.leak)
        logits = self.mass(g)
        return {"S": self.support(g).reshape(-1, self.M, 3), "delta": torch.softmax(logits, dim=-1),
                "delta_logits": logits}
