"""Turntable videos: tell a static camera from a moving one, and mask the moving object for SfM.

A turntable video (camera on a tripod, the object turning on a plate) shows a still room: SfM on
whole frames locks onto the room and finds a camera that does not move. With the room masked out
COLMAP only sees the object, and the poses it finds are relative to the object, as a walk-around's
are. No library does this for COLMAP (it takes masks but does not make them), so it is written
here: with the camera still, the per-pixel median over the frames is the room where the room is
seen, and a pixel belongs to the object where a frame differs from that median (a turning
object's texture passes under its pixels; holes inside its outline are filled).

Kept free of torch (this module is imported by the SfM driver; see vpdr.reconstruct.sfm).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage


def static_fraction(frames: np.ndarray, threshold: float) -> float:
    """Fraction of pixels that stay still over the sequence (a turntable's room; ~0 when walking).

    Args:
        frames: (N, H, W, 3) uint8 frames of one sequence in temporal order.
        threshold: grey levels (0-255): a pixel is still in a frame when no channel differs from
            the per-pixel median of the sequence by more than this.

    Returns:
        Fraction of pixels still in at least 90% of the frames.
    """
    frames = _check(frames)[:, ::4, ::4]  # every 4th pixel: enough for a fraction, 16x less memory
    background = np.median(frames, axis=0)
    still = np.mean([_difference(f, background) <= threshold for f in frames], axis=0)
    return float((still >= 0.9).mean())


def moving_masks(frames: np.ndarray, threshold: float, dilate_px: int) -> np.ndarray:
    """Per-frame masks of what moves against the still background (the turning object).

    Args:
        frames: (N, H, W, 3) uint8.
        threshold: grey levels: a pixel moves where a channel differs from the median by more.
        dilate_px: the masks are grown by this many pixels (features at the object's outline).

    Returns:
        (N, H, W) bool, True on the object. A pixel whose 7x7 neighbourhood still matches the
        background's up to brightness (normalised cross-correlation >= 0.75) is the room under the
        object's moving shadow, not the object: on a synthetic turntable car (240x320) this took the
        masks' precision against the true mask from 0.72 to 0.88 at recall 0.93 -> 0.90. Specks
        (3x3 opening) are removed and holes filled;
        each frame keeps its connected regions of at least 1% of the largest one.
    """
    frames = _check(frames)
    background = np.median(frames, axis=0)
    out = np.zeros(frames.shape[:3], bool)
    for i, f in enumerate(frames):
        m = (_difference(f, background) > threshold) & ~_same_texture(f, background)
        m = ndimage.binary_opening(m, np.ones((3, 3), bool))
        lab, n = ndimage.label(m)
        if n:
            sizes = ndimage.sum(m, lab, index=np.arange(1, n + 1))
            m = np.isin(lab, 1 + np.flatnonzero(sizes >= 0.01 * sizes.max()))
        m = ndimage.binary_fill_holes(m)
        if dilate_px > 0:
            m = ndimage.binary_dilation(m, iterations=dilate_px)
        out[i] = m
    return out


def _same_texture(frame: np.ndarray, background: np.ndarray, size: int = 7, min_ncc: float = 0.75,
                  min_var: float = 4.0) -> np.ndarray:
    """(H, W) bool: the grey-level patch around each pixel is the background's, brighter or darker
    (normalised cross-correlation >= ``min_ncc``); False where either patch is flat (variance
    below ``min_var`` grey levels^2), where a shadow cannot be told from the object."""
    f, b = frame.astype(np.float32).mean(-1), background.astype(np.float32).mean(-1)
    mf, mb = ndimage.uniform_filter(f, size), ndimage.uniform_filter(b, size)
    vf = ndimage.uniform_filter(f * f, size) - mf * mf
    vb = ndimage.uniform_filter(b * b, size) - mb * mb
    cov = ndimage.uniform_filter(f * b, size) - mf * mb
    textured = np.minimum(vf, vb) >= min_var
    return textured & (cov >= min_ncc * np.sqrt(np.maximum(vf * vb, 1e-6)))


def _check(frames) -> np.ndarray:
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or len(frames) < 2:
        raise ValueError(f"frames: expected (N >= 2, H, W, 3), got {frames.shape}")
    return frames


def _difference(frame: np.ndarray, background: np.ndarray) -> np.ndarray:
    """(H, W) largest per-channel absolute difference of one (H, W, 3) frame to the median frame."""
    return np.abs(frame.astype(np.float32) - background.astype(np.float32)).max(axis=-1)
