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


def view_azimuths(R: np.ndarray) -> np.ndarray:
    """(N,) azimuth (radians) of the viewing directions of (N, 3, 3) world-to-camera rotations about
    the normal of their least-squares plane: the axis a walk-around turns about, found from the
    poses alone (any gauge; its sign is arbitrary). A camera's viewing direction is R^T e_z = R[2]."""
    axes = R[:, 2]
    c = axes - axes.mean(0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    return np.arctan2(c @ vt[1], c @ vt[0])


def winding(R: np.ndarray, R_hat: np.ndarray) -> tuple[int, float]:
    """How many times a video's answers go round while its camera goes round once.

    Args:
        R, R_hat: (N, 3, 3) the store's and the network's rotations of the video's frames.

    Returns:
        (d, r): the d in {0, 1, 2} (either sign) for which the predicted azimuths minus d times the
        true ones are most concentrated, and that concentration (mean resultant length, [0, 1]). 1:
        the answers follow the camera; 2: each half of the walk-around is answered as the whole (what
        a network that cannot tell a car's front from its back settles on: README "Why stage 1's
        plateau"); 0: the answers do not go round (also when their viewing directions spread less
        than a quarter as far as the true ones, and then r = 0). A few frames answered half a turn off do not
        change d, as they would a sum of azimuth steps. (Written here: no library scores this.)
    """
    spread = lambda Q: float(np.sqrt(np.mean(np.sum((Q[:, 2] - Q[:, 2].mean(0)) ** 2, -1))))  # noqa: E731
    if spread(R_hat) < 0.25 * spread(R):
        return 0, 0.0  # the answers barely move: their plane, hence their azimuths, are noise
    a, b = view_azimuths(R), view_azimuths(R_hat)
    best = (0, -1.0)
    for d in (0, 1, -1, 2, -2):
        r = float(np.abs(np.mean(np.exp(1j * (b - d * a)))))
        if r > best[1] + 1e-9:
            best = (abs(d), r)
    return best
