"""Predictions of every method on a test set, as arrays (network input resolution)."""

from __future__ import annotations

import numpy as np
import torch

from vpdr.data.pairs import frame_to_input


def network_inputs(images: np.ndarray, K: np.ndarray, height: int, width: int):
    """Test images and intrinsics resized to the network's input: (N,3,h,w) tensor, (N,3,3) tensor."""
    xs = [frame_to_input(im, k, height, width) for im, k in zip(images, K, strict=True)]
    return torch.stack([x["image"] for x in xs]), torch.stack([x["K"] for x in xs])


@torch.no_grad()
def vpdr_outputs(model, images: np.ndarray, K: np.ndarray, batch: int = 16, seed: int = 0,
                 with_clouds: bool = True) -> dict[str, np.ndarray]:
    """VpDR-Net outputs for a test set.

    Returns:
        dict of arrays: R (N,3,3), T (N,3), sigma_R (N,), sigma_T (N,), and with the depth branch
        depth, sigma_depth (N,h,w), K_net (N,3,3); with Phi_pcl and ``with_clouds``: S (N,M,3),
        delta (N,M) (global frame, network units) and P_global (N,n,3) the partial cloud.
    """
    c = model.config
    x, Kn = network_inputs(images, K, c.height, c.width)
    model.eval()
    g = torch.Generator().manual_seed(seed)
    parts: dict[str, list] = {}
    for i in range(0, len(x), batch):
        out = model(x[i:i + batch])
        if with_clouds and model.pcl is not None:
            out.update(model.complete_pointcloud(out, Kn[i:i + batch], n_points=c.pcl_points_test, generator=g))
        for k, v in out.items():
            if k in ("R", "T", "sigma_R", "sigma_T", "depth", "sigma_depth", "S", "delta", "P_global"):
                parts.setdefault(k, []).append(v.cpu().numpy())
    res = {k: np.concatenate(v) for k, v in parts.items()}
    res["K_net"] = Kn.numpy()
    return res


@torch.no_grad()
def vpnet_outputs(model, images: np.ndarray, K: np.ndarray, batch: int = 32) -> dict[str, np.ndarray]:
    """VPNet: R (N,3,3) at the arg-max Euler bins, T (N,3), confidence (N,)."""
    c = model.config
    x, _ = network_inputs(images, K, c.height, c.width)
    model.eval()
    parts: dict[str, list] = {}
    for i in range(0, len(x), batch):
        for k, v in model.decode(model(x[i:i + batch])).items():
            parts.setdefault(k, []).append(v)
    return {k: np.concatenate(v) for k, v in parts.items()}
