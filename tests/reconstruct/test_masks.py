"""Turntable videos (vpdr.reconstruct.masks and SfMConfig.object_masks) against the generator's
ground truth: the static camera is told from a walk-around, the moving object's masks match the
true masks, and COLMAP on the masked frames finds the cameras relative to the object."""

from __future__ import annotations

import numpy as np
import pytest

from vpdr.geometry import align_poses_sim3, geodesic_angle
from vpdr.io import sequence as seqio
from vpdr.reconstruct import masks
from vpdr.reconstruct.sfm import SfMConfig, run_sfm

synth = pytest.importorskip("vpdr.synth", reason="vpdr.synth (the generator) is not available")


def _sequence(tmp_path, capture: str, category: str = "car", seed: int = 0, H: int = 120, W: int = 160,
              n: int = 24):
    cfg = synth.SynthConfig(capture=capture, height=H, width=W, n_frames=(n, n), max_step_deg=0, gt_points=500)
    synth.generate_sequence(category, seed, tmp_path / "seq", tmp_path / "gt", cfg, seed=seed)
    frames = np.stack([seqio.read_rgb(p) for p in seqio.list_frames(tmp_path / "seq" / seqio.RGB_DIR)])
    with np.load(tmp_path / "gt" / seqio.FRAMES) as z:
        true_mask = z["mask"]
    return frames, true_mask


@pytest.mark.parametrize("category", ["car", "chair"])
def test_a_turntable_is_told_from_a_walk_around_and_its_object_is_masked(tmp_path, category):
    """Measured (120x160, 24 frames, seed 0): still pixels 0.48 (car) / 0.52 (chair) on turntables,
    0.00 on walk-arounds (the threshold is 0.25); the moving region against the true masks:
    precision 0.92 / 0.92, recall 0.91 / 0.92; grown by the default 3 px (features at the outline)
    recall 0.99 / 0.99."""
    cfg = SfMConfig()
    frames, true_mask = _sequence(tmp_path / "t", "turntable", category)
    walk, _ = _sequence(tmp_path / "w", "walkaround", category)
    assert masks.static_fraction(frames, cfg.mask_threshold) > 0.4
    assert masks.static_fraction(walk, cfg.mask_threshold) < 0.05
    m = masks.moving_masks(frames, cfg.mask_threshold, 0)
    tp = (m & true_mask).sum()
    precision, recall = tp / m.sum(), tp / true_mask.sum()
    assert precision > 0.85 and recall > 0.85, (precision, recall)
    grown = masks.moving_masks(frames, cfg.mask_threshold, cfg.mask_dilate_px)
    assert (grown & true_mask).sum() / true_mask.sum() > 0.95


def test_masks_reject_bad_input():
    with pytest.raises(ValueError, match=r"frames: expected \(N >= 2, H, W, 3\)"):
        masks.static_fraction(np.zeros((1, 8, 8, 3), np.uint8), 12.0)
    with pytest.raises(ValueError, match="SfMConfig.object_masks"):
        run_sfm(".", ".", None, SfMConfig(object_masks="sometimes"))


@pytest.mark.slow
def test_turntable_video_is_reconstructed_relative_to_the_object(tmp_path):
    """A car turning 10 degrees per frame before a still camera (240x320, 36 frames, intrinsics
    estimated): detected, masked, and COLMAP's cameras agree with the object-relative ground truth
    (measured 0.34-0.42 deg median on cars, 0.52 on a chair; on whole frames the same video fails:
    the room holds still, 87 deg)."""
    _sequence(tmp_path, "turntable", "car", seed=0, H=240, W=320, n=36)
    res = run_sfm(tmp_path / "seq" / seqio.RGB_DIR, tmp_path / "sfm", None, SfMConfig(threads=2))
    assert res.masks.startswith("turntable"), res.masks
    assert (tmp_path / "sfm" / "masks" / "000000.png.png").exists()
    assert res.ok, res.reason
    m = res.registered
    assert m.mean() >= 0.9
    cams = seqio.read_cameras(tmp_path / "gt" / seqio.CAMERAS)
    a = align_poses_sim3(res.R[m], res.T[m], cams["R"][m], cams["T"][m])
    err = np.degrees(geodesic_angle(a["R"], cams["R"][m]))
    assert np.median(err) < 2.0, np.median(err)
