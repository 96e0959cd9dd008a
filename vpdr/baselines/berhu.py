"""BerHu-Net (Laina et al. 2016 as the paper's depth baseline): MC-dropout confidence.

The BerHu loss itself is :func:`vpdr.losses.berhu_loss`.
"""

from __future__ import annotations

import torch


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
