"""Warping a synthetic car sequence (vpdr.synth, read back through vpdr.io.sequence) against its
ground truth: another frame's render and depth, an oracle resampler, and hole statistics."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from vpdr.augment import AugmentConfig, sample_perturbation, scene_centre_depth, warp
from vpdr.geometry import depth_to_points, project, relative_pose, transform_points

PAIRS = [(0, 1), (1, 0), (1, 2), (2, 1)]


def warp_pair(seq, a, b, cfg=None):
    dR, dT = relative_pose(seq["R"][a], seq["T"][a], seq["R"][b], seq["T"][b])
    return warp(seq["image"][a:a + 1], seq["depth"][a:a + 1], seq["K"][a:a + 1].float(), dR[None].float(),
                dT[None].float(), cfg=cfg)


def psnr(x, y, m):
    return float(-10 * torch.log10(((x - y) ** 2).mean(0)[m].mean()))


@pytest.mark.parametrize("a, b", PAIRS)
def test_warp_to_another_frame_matches_its_render_and_depth(car_sequence, a, b):
    # texture_scales (2, 5, 12): the default (3, 12, 40) speckle is aliased at 240x320 and limits
    # any resampler, even an oracle that knows the target depth, to 23-28 dB (see the next test)
    seq = car_sequence((2.0, 5.0, 12.0))
    out = warp_pair(seq, a, b)
    m = seq["mask"][b] & ~out["hole"][0]
    assert float(m.sum()) > 0.9 * float(seq["mask"][b].sum())  # few object pixels are holes
    assert psnr(out["image"][0], seq["image"][b], m) > 25.0  # measured 27.6, 30.1, 29.8, 30.1 dB
    rel = ((out["depth"][0] - seq["depth"][b]).abs() / seq["depth"][b])[m]
    assert float(rel.median()) < 0.01  # measured 1.5e-6 to 2.7e-6 (median abs-rel)


@pytest.mark.parametrize("a, b", PAIRS[:2])
def test_as_good_as_an_oracle_backward_warp_on_the_default_texture(car_sequence, a, b):
    """Oracle: sample frame a bilinearly where frame b's *ground-truth* depth says each pixel
    came from (visible pixels only). Forward splatting has to find that depth itself."""
    seq = car_sequence((3.0, 12.0, 40.0))
    out = warp_pair(seq, a, b)
    H, W = seq["depth"].shape[1:]
    dR, dT = relative_pose(seq["R"][b], seq["T"][b], seq["R"][a], seq["T"][a])  # b -> a
    X = transform_points(dR, dT, depth_to_points(seq["depth"][b].double(), seq["K"][b]).reshape(-1, 3))
    uv, z = project(seq["K"][a], X)
    grid = torch.stack([uv[:, 0] / (W - 1) * 2 - 1, uv[:, 1] / (H - 1) * 2 - 1], -1)
    grid = grid.reshape(1, H, W, 2).float()
    oracle = F.grid_sample(seq["image"][a:a + 1], grid, align_corners=True)[0]
    z_src = F.grid_sample(seq["depth"][a][None, None], grid, mode="nearest", align_corners=True)[0, 0]
    visible = (z_src - z.reshape(H, W).float()).abs() < 0.02 * z_src
    m = seq["mask"][b] & visible & ~out["hole"][0]
    p_fwd, p_oracle = psnr(out["image"][0], seq["image"][b], m), psnr(oracle, seq["image"][b], m)
    assert p_fwd > p_oracle - 0.5, (p_fwd, p_oracle)  # measured 22.88 vs 22.79, 27.46 vs 27.61 dB


def hole_fractions(seq, cfg, n=12, seed=0):
    """(n,) hole fractions of n random perturbations of frame 0 (same seed = same raw draws)."""
    img, D = seq["image"][:1].expand(n, -1, -1, -1), seq["depth"][:1].expand(n, -1, -1)
    K = seq["K"][:1].float()
    dc = scene_centre_depth(D)
    dR, dT = sample_perturbation(n, dc, cfg, torch.Generator().manual_seed(seed))
    out = warp(img, D, K.expand(n, 3, 3), dR, dT, cfg=cfg)
    return out["hole"].float().mean(dim=(1, 2))


def test_hole_fraction_grows_with_the_perturbation_and_shrinks_with_the_forward_bias(car_sequence):
    seq = car_sequence((3.0, 12.0, 40.0), size=(120, 160))
    assert float(seq["depth"].gt(0).float().mean()) == 1.0  # walls everywhere: every hole is the warp's
    base = dict(rotation_deg=2.0, orbit_deg=5.0, translation=0.03)
    means = []
    for s in (0.5, 1.0, 2.0, 4.0):
        cfg = AugmentConfig(**{k: v * s for k, v in base.items()}, forward_bias=0.0)
        means.append(float(hole_fractions(seq, cfg).mean()))
    # measured 0.017, 0.041, 0.087, 0.176
    assert all(x < y for x, y in zip(means[:-1], means[1:], strict=True)), means
    scaled = {k: v * 2.0 for k, v in base.items()}
    h0 = hole_fractions(seq, AugmentConfig(**scaled, forward_bias=0.0))
    hf = hole_fractions(seq, AugmentConfig(**scaled, forward_bias=0.15))
    # measured 0.039 vs 0.087
    assert float(hf.mean()) < 0.8 * float(h0.mean()), (float(hf.mean()), float(h0.mean()))
    assert float((hf < h0).float().mean()) >= 0.75  # paired draws: same rotations and lateral moves


def test_crack_filling_with_nearest_splats_fills_holes_without_losing_psnr(car_sequence):
    seq = car_sequence((2.0, 5.0, 12.0))
    raw = warp_pair(seq, 1, 2, AugmentConfig(splat="nearest", fill_cracks=False))
    filled = warp_pair(seq, 1, 2, AugmentConfig(splat="nearest", fill_cracks=True))
    mask = seq["mask"][2]
    m_raw, m_fill = mask & ~raw["hole"][0], mask & ~filled["hole"][0]
    assert float(m_fill.sum()) > float(m_raw.sum())  # measured 9986 -> 10022 object pixels
    p_raw = psnr(raw["image"][0], seq["image"][2], m_raw)
    p_fill = psnr(filled["image"][0], seq["image"][2], m_fill)
    assert p_fill > p_raw - 0.3, (p_fill, p_raw)  # measured 30.09 -> 30.01 dB
