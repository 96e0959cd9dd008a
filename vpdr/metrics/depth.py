"""Cumulative RMS depth error (the paper's figure 4)."""

from __future__ import annotations

import numpy as np


def cumulative_rms(err, key, descending: bool = False, n_points: int = 100):
    """RMS of ``err`` over the fraction of pixels ranked first by ``key``.

    Figure 4 ranks pixels by ground-truth depth (ascending: near first) and by predicted
    confidence (descending: most confident first).

    Args:
        err: (P,) per-pixel depth errors (prediction - ground truth), valid pixels only.
        key: (P,) ranking key.
        descending: rank by decreasing key.
        n_points: samples of the curve.

    Returns:
        (fraction (n_points,), rms (n_points,)): rms[k] is the RMS of the first fraction[k]
        of the ranked pixels.
    """
    err = np.asarray(err, np.float64).ravel()
    key = np.asarray(key, np.float64).ravel()
    if err.shape != key.shape or err.size == 0:
        raise ValueError(f"err and key: expected equal non-empty shapes, got {err.shape}, {key.shape}")
    order = np.argsort(-key if descending else key, kind="stable")
    cum = np.cumsum(err[order] ** 2)
    frac = np.linspace(1.0 / n_points, 1.0, n_points)
    k = np.maximum(np.round(frac * err.size).astype(int), 1)
    return frac, np.sqrt(cum[k - 1] / k)
