"""A structured-light depth sensor model (Kinect-v1-like) applied to clean z-depth."""

from __future__ import annotations

import cv2
import numpy as np

from vpdr.synth.config import SynthConfig


def sensor_depth(
    depth: np.ndarray, cos_incidence: np.ndarray, rng: np.random.Generator, cfg: SynthConfig
) -> np.ndarray:
    """Noisy depth with holes, as a consumer RGBD camera returns it.

    Steps: depth-dependent Gaussian noise (``std = a + b (z - z0)^2``), disparity quantization
    (``z = bf / d`` with ``d`` rounded to ``depth_disparity_step``), then holes: outside the
    sensor range, at grazing incidence, at depth discontinuities (3x3 relative jump, dilated
    once, as the projector's shadow does), and random dropouts (small blobs). Millimetre
    quantization happens when the PNG is written.

    Args:
        depth: (H, W) float32 clean z-depth, metres, 0 = no surface.
        cos_incidence: (H, W) |cos| of the incidence angle (0 = no surface).

    Returns:
        (H, W) float32 metres, 0 = hole.
    """
    if depth.shape != cos_incidence.shape or depth.ndim != 2:
        raise ValueError(
            f"depth, cos_incidence: expected equal (H, W), got {depth.shape}, {cos_incidence.shape}"
        )
    z = depth.astype(np.float64)
    valid = z > 0
    a, b, z0 = cfg.depth_noise
    noisy = z + rng.normal(size=z.shape) * (a + b * (z - z0) ** 2)
    if cfg.depth_disparity_bf > 0:
        disp = cfg.depth_disparity_bf / np.maximum(noisy, 1e-6)
        disp = np.maximum(np.round(disp / cfg.depth_disparity_step), 1.0) * cfg.depth_disparity_step
        noisy = cfg.depth_disparity_bf / disp
    lo, hi = cfg.depth_range
    valid &= (noisy >= lo) & (noisy <= hi)
    valid &= cos_incidence >= np.cos(np.deg2rad(cfg.depth_grazing_deg))
    zz = np.where(z > 0, z, np.inf).astype(np.float32)
    k = np.ones((3, 3), np.uint8)
    zmax = cv2.dilate(np.where(z > 0, z, 0).astype(np.float32), k)
    zmin = cv2.erode(zz, k)
    edge = (zmax - zmin) > cfg.depth_edge_threshold * np.where(z > 0, z, 1.0)
    edge = cv2.dilate(edge.astype(np.uint8), k).astype(bool)
    valid &= ~edge
    if cfg.depth_dropout > 0:
        seeds = (rng.random(z.shape) < cfg.depth_dropout / 3.0).astype(np.uint8)
        valid &= ~cv2.dilate(seeds, np.ones((2, 2), np.uint8)).astype(bool)
    return np.where(valid, noisy, 0.0).astype(np.float32)
