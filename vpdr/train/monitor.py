"""Training-set diagnostics: the relative rotation error of a network on the pairs of a store."""

from __future__ import annotations

import numpy as np
import torch

from vpdr.data.pairs import frame_to_input
from vpdr.io import open_store
from vpdr.metrics.pose import relative_pose_errors


@torch.no_grad()
def predict_store_poses(model, store, max_frames: int | None = None, batch: int = 32, inputs=None) -> dict:
    """The network's poses for (evenly spaced) frames of a store, in eval mode.

    ``inputs(f)`` gives frame ``f``'s network input image (3, h, w) (e.g. the training loader's
    object crop, :meth:`vpdr.data.PairBatches.frame_input`); default: the whole frame resized.

    Returns:
        dict: ``index`` (n,) frame indices, ``R``/``T`` the store's poses, ``R_hat`` (n, 3, 3),
        ``T_hat`` (n, 3) the predicted ones (float64).
    """
    st = open_store(store)
    P = st.poses()
    n = len(st)
    idx = np.arange(n)
    if max_frames and n > max_frames:
        idx = np.linspace(0, n - 1, max_frames).round().astype(int)
    c = model.config
    was = model.training
    model.eval()
    images = st["images"]
    R_hat, T_hat = [], []
    for i in range(0, len(idx), batch):
        x = torch.stack([frame_to_input(images[f], P["K"][f], c.height, c.width)["image"] if inputs is None
                         else inputs(int(f)) for f in idx[i:i + batch]])
        out = model(x)
        R_hat.append(out["R"].double().numpy())
        T_hat.append(out["T"].double().numpy())
    model.train(was)
    return {"index": idx, "R": P["R"][idx], "T": P["T"][idx], "R_hat": np.concatenate(R_hat),
            "T_hat": np.concatenate(T_hat)}


def relative_rotation_errors(model, store, max_frames: int | None = 64, inputs=None) -> np.ndarray:
    """e_R^rel (degrees) over all pairs of (up to ``max_frames`` evenly spaced) frames of a store
    (``inputs``: as :func:`predict_store_poses`)."""
    p = predict_store_poses(model, store, max_frames, inputs=inputs)
    e_R, _ = relative_pose_errors(p["R"], p["T"], p["R_hat"], p["T_hat"])
    return e_R
