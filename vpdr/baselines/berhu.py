"""BerHu-Net (Laina et al. 2016 as the paper's depth baseline): BerHu loss and MC-dropout confidence."""

from __future__ import annotations

import torch


def berhu_loss(pred: torch.Tensor, target: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Reverse Huber loss with the adaptive cut-off ``c = 0.2 max|e|`` over the batch.

    ``B(e) = |e|`` for ``|e| <= c`` else ``(e^2 + c^2) / (2c)``, averaged over valid pixels.

    Args:
        pred, target: (B, H, W) depth; valid: (B, H, W) bool.
    """
    e = (pred - target)[valid]
    if e.numel() == 0:
        return pred.sum() * 0.0
    a = e.abs()
    c = (0.2 * a.max()).detach().clamp_min(1e-6)
    return torch.where(a <= c, a, (e * e + c * c) / (2 * c)).mean()


@torch.no_grad()
def mc_dropout_depth(model, image: torch.Tensor, passes: int = 70, generator_seed: int = 0):
    """Depth and MC-dropout confidence (supplementary B.1).

    ``passes`` forward passes with dropout on give the per-pixel variance; the final pass without
    dropout gives the depth. Confidence is ``-variance`` (higher = more confident).

    Args:
        model: a VpDR-Net with ``depth_dropout > 0``; image: (B, 3, H, W).

    Returns:
        (depth (B, H, W), confidence (B, H, W)).
    """
    was_training = model.training
    torch.manual_seed(generator_seed)
    model.eval()
    for m in model.modules():  # dropout on, batch-norm statistics frozen
        if isinstance(m, torch.nn.modules.dropout._DropoutNd):
            m.train()
    samples = torch.stack([model(image)["depth"] for _ in range(passes)])
    model.eval()
    depth = model(image)["depth"]
    model.train(was_training)
    return depth, -samples.var(dim=0)
