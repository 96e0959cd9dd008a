"""Forward warping: exact cases (identity, integer shifts with occlusion), z-buffer ties against a
reference loop, cracks, batching and input checks."""

from __future__ import annotations

import itertools

import pytest
import torch

from vpdr.augment import AugmentConfig, warp
from vpdr.geometry import depth_to_points, project, transform_points

MODES = [dict(splat=s, colour=c, blend_tolerance=t)
         for s, c, t in itertools.product(("bilinear", "nearest"), ("backward", "splat"), (0.01, 0.0))]


def intrinsics(H, W, f=100.0, B=1, dtype=torch.float32):
    K = torch.tensor([[f, 0.0, (W - 1) / 2], [0.0, f, (H - 1) / 2], [0.0, 0.0, 1.0]], dtype=dtype)
    return K.expand(B, 3, 3).clone()


def identity(B, dtype=torch.float32):
    return torch.eye(3, dtype=dtype).expand(B, 3, 3).clone(), torch.zeros(B, 3, dtype=dtype)


def smooth_texture(H, W, B=1):
    v, u = torch.meshgrid(torch.arange(H, dtype=torch.float64), torch.arange(W, dtype=torch.float64),
                          indexing="ij")
    return texture(u, v).float().expand(B, 3, H, W).clone()


def texture(u, v):
    """(3, ...) smooth colours at (possibly fractional) pixel coordinates."""
    return torch.stack([0.5 + 0.3 * torch.sin(0.3 * u) * torch.cos(0.2 * v),
                        0.5 + 0.2 * torch.cos(0.25 * u + 0.1 * v), 0.4 + 0.3 * torch.sin(0.15 * v)])


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_identity_returns_the_input_exactly(mode, dtype):
    g = torch.Generator().manual_seed(0)
    B, H, W = 3, 24, 32
    image = torch.rand(B, 4, H, W, generator=g, dtype=dtype)  # any channel count
    depth = (1.0 + 2.0 * torch.rand(B, H, W, generator=g)).to(dtype)  # rough: no crack looks smooth
    depth[torch.rand(B, H, W, generator=g) < 0.1] = 0.0
    valid = depth > 0
    K = intrinsics(H, W, B=B, dtype=dtype)
    out = warp(image, depth, K, *identity(B, dtype), cfg=AugmentConfig(**mode))
    assert torch.equal(out["hole"], ~valid)  # no holes where depth is valid, holes where it is not
    assert torch.equal(out["depth"][valid], depth[valid])
    m = valid[:, None].expand_as(image)
    assert torch.equal(out["image"][m], image[m])
    assert bool((out["image"][~m] == 0).all()) and bool((out["depth"][~valid] == 0).all())


def two_planes(H=20, W=30):
    """Back plane at z = 2, a front square at z = 1 (rows 5..14, columns 10..17)."""
    depth = torch.full((1, H, W), 2.0)
    depth[0, 5:15, 10:18] = 1.0
    g = torch.Generator().manual_seed(1)
    image = torch.rand(1, 3, H, W, generator=g)
    return image, depth


@pytest.mark.parametrize("mode", MODES)
def test_integer_shift_with_occlusion_is_exact(mode):
    # the camera moves 0.04 right: with f = 100 the front square shifts 4 px left, the back plane 2 px
    image, depth = two_planes()
    H, W = depth.shape[1:]
    dR, dT = identity(1)
    dT[0, 0] = -0.04
    out = warp(image, depth, intrinsics(H, W), dR, dT, cfg=AugmentConfig(**mode, hole_value=-1.0))
    exp_img = torch.full_like(image, -1.0)
    exp_z = torch.zeros_like(depth)
    exp_hole = torch.ones_like(depth, dtype=torch.bool)
    for u in range(W):  # tiny reference by hand: back plane first, the front square over it
        for v in range(H):
            s = u + 2
            if s < W and depth[0, v, s] == 2.0:
                exp_img[0, :, v, u], exp_z[0, v, u], exp_hole[0, v, u] = image[0, :, v, s], 2.0, False
            s = u + 4
            if s < W and depth[0, v, s] == 1.0:
                exp_img[0, :, v, u], exp_z[0, v, u], exp_hole[0, v, u] = image[0, :, v, s], 1.0, False
    assert int(exp_hole.sum()) == 2 * 10 + 2 * (H - 0)  # the disoccluded strip and the right border
    assert torch.equal(out["hole"], exp_hole)
    assert torch.equal(out["depth"], exp_z)
    assert torch.equal(out["image"], exp_img)  # holes keep hole_value: never another colour


def reference_nearest_zbuffer(image, depth, K, dR, dT):
    """Loop over source pixels in order: the nearest depth wins, ties keep the first (smallest) index."""
    B, C, H, W = image.shape
    X = transform_points(dR, dT, depth_to_points(depth, K).reshape(B, H * W, 3))
    uv, z = project(K, X)
    uv = torch.round(uv * 256.0) / 256.0
    out = torch.zeros_like(image)
    best = torch.full((B, H, W), float("inf"), dtype=depth.dtype)
    for b in range(B):
        for i in range(H * W):
            u, v = int(torch.round(uv[b, i, 0])), int(torch.round(uv[b, i, 1]))
            if 0 <= u < W and 0 <= v < H and z[b, i] < best[b, v, u]:
                best[b, v, u] = z[b, i]
                out[b, :, v, u] = image[b, :, i // W, i % W]
    return out, torch.where(torch.isinf(best), torch.zeros_like(best), best)


def test_ties_break_to_the_smallest_source_index_like_a_reference_loop():
    # moving back shrinks the view: many samples of equal depth per target pixel (ties)
    H, W = 12, 16
    depth = torch.full((1, H, W), 2.0, dtype=torch.float64)
    depth[0, 3:9, 4:10] = 3.0
    image = torch.rand(1, 3, H, W, generator=torch.Generator().manual_seed(2), dtype=torch.float64)
    K = intrinsics(H, W, f=20.0, dtype=torch.float64)
    dR, dT = identity(1, torch.float64)
    dT[0] = torch.tensor([0.013, -0.021, 1.5], dtype=torch.float64)
    cfg = AugmentConfig(splat="nearest", blend_tolerance=0.0, colour="splat", fill_cracks=False)
    out = warp(image, depth, K, dR, dT, cfg=cfg)
    ref_img, ref_z = reference_nearest_zbuffer(image, depth, K, dR, dT)
    assert torch.equal(out["depth"], ref_z)
    assert torch.equal(out["image"][:, :, ~out["hole"][0]], ref_img[:, :, ~out["hole"][0]])
    again = warp(image, depth, K, dR, dT, cfg=cfg)
    assert all(torch.equal(out[k], again[k]) for k in out)


@pytest.mark.parametrize("min_nb, remaining", [(6, 0.18), (4, 0.0)])
def test_magnification_cracks_are_filled_with_the_right_colour_and_the_rest_stay_holes(min_nb, remaining):
    # nearest splatting of a plane magnified 1.25x leaves crack lines (1 row and 1 column in 5)
    H, W = 40, 48
    depth = torch.full((1, H, W), 2.0)
    image = smooth_texture(H, W)
    K = intrinsics(H, W, f=60.0)
    dR, dT = identity(1)
    dT[0, 2] = -0.4  # z: 2 -> 1.6
    base = dict(splat="nearest", crack_min_neighbours=min_nb)
    raw = warp(image, depth, K, dR, dT, cfg=AugmentConfig(**base, fill_cracks=False))
    filled = warp(image, depth, K, dR, dT, cfg=AugmentConfig(**base, fill_cracks=True))
    inner = (slice(None), slice(3, H - 3), slice(3, W - 3))
    assert float(raw["hole"][inner].float().mean()) == pytest.approx(1 / 3, abs=0.02)  # 1 - (4/5)^2
    # 6 neighbours fill straight crack lines; crossings and the 4 pixels next to them (5/25) need 4
    assert float(filled["hole"][inner].float().mean()) == pytest.approx(remaining, abs=0.01)
    assert torch.equal(filled["hole"] | filled["crack"], raw["hole"])  # unfilled holes stay marked
    # truth: the texture at the source position of each target pixel (the plane stays at z = 2)
    v, u = torch.meshgrid(torch.arange(H, dtype=torch.float64), torch.arange(W, dtype=torch.float64),
                          indexing="ij")
    us, vs = (u - (W - 1) / 2) / 1.25 + (W - 1) / 2, (v - (H - 1) / 2) / 1.25 + (H - 1) / 2
    truth = texture(us, vs).float()
    c = filled["crack"][0]
    psnr = -10 * torch.log10(((filled["image"][0] - truth) ** 2).mean(0)[c].mean())
    assert psnr > 45  # measured 58.9 dB (6) and 57.2 dB (4): the colour is sampled where the source saw it
    assert torch.allclose(filled["depth"][0][c], torch.full_like(filled["depth"][0][c], 1.6), rtol=1e-5)


@pytest.mark.parametrize("colour", ["backward", "splat"])
def test_a_hole_between_surfaces_of_different_depth_is_not_a_crack(colour):
    H, W = 10, 12
    depth = torch.full((1, H, W), 2.0)
    depth[0, :, 6:] = 2.2  # a 10% step
    valid = torch.ones_like(depth, dtype=torch.bool)
    valid[0, 5, 6] = False  # on the step: 8 valid neighbours that disagree
    valid[0, 5, 2] = False  # inside the flat part: 8 agreeing neighbours
    cfg = AugmentConfig(colour=colour)
    out = warp(smooth_texture(H, W), depth, intrinsics(H, W), *identity(1), valid=valid, cfg=cfg)
    assert bool(out["hole"][0, 5, 6]) and not bool(out["crack"][0, 5, 6])
    if colour == "splat":  # the flat-part pixel is filled from its neighbours
        assert bool(out["crack"][0, 5, 2]) and not bool(out["hole"][0, 5, 2])
        assert float(out["depth"][0, 5, 2]) == pytest.approx(2.0)
    else:  # a depth is found but no source pixel holds its colour: it stays a hole
        assert bool(out["hole"][0, 5, 2]) and not bool(out["crack"][0, 5, 2])


def test_a_batch_is_warped_like_its_samples():
    g = torch.Generator().manual_seed(5)
    B, H, W = 4, 16, 20
    image = torch.rand(B, 3, H, W, generator=g)
    depth = 1.5 + 0.3 * torch.rand(B, H, W, generator=g)
    K = intrinsics(H, W, f=30.0, B=B)
    dR = torch.linalg.matrix_exp(torch.tensor([[0.0, -1, 0], [1, 0, 0], [0, 0, 0]]) * 0.03).expand(B, 3, 3)
    dT = 0.05 * torch.randn(B, 3, generator=g)
    out = warp(image, depth, K, dR, dT)
    for b in range(B):
        one = warp(image[b:b + 1], depth[b:b + 1], K[b:b + 1], dR[b:b + 1], dT[b:b + 1])
        assert all(torch.equal(out[k][b:b + 1], one[k]) for k in out)


def test_points_behind_the_camera_are_dropped():
    H, W = 8, 10
    depth = torch.full((1, H, W), 1.0)
    dR, dT = identity(1)
    dT[0, 2] = -1.5  # everything ends up behind the camera
    out = warp(torch.rand(1, 3, H, W), depth, intrinsics(H, W), dR, dT)
    assert bool(out["hole"].all()) and bool((out["depth"] == 0).all())


def test_shape_errors():
    img, D, K = torch.rand(2, 3, 8, 10), torch.ones(2, 8, 10), intrinsics(8, 10, B=2)
    dR, dT = identity(2)
    with pytest.raises(ValueError, match="depth"):
        warp(img, D[:, :4], K, dR, dT)
    with pytest.raises(ValueError, match="dT"):
        warp(img, D, K, dR, dT[:1])
    with pytest.raises(ValueError, match="image"):
        warp(img[0], D, K, dR, dT)
    with pytest.raises(ValueError, match="valid"):
        warp(img, D, K, dR, dT, valid=torch.ones(2, 8, 9, dtype=torch.bool))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_matches_cpu():
    g = torch.Generator().manual_seed(6)
    B, H, W = 4, 30, 40
    v, u = torch.meshgrid(torch.arange(H, dtype=torch.float32), torch.arange(W, dtype=torch.float32),
                          indexing="ij")
    depth = (2.0 + 0.01 * u + 0.3 * (u > 20).float()).expand(B, H, W).clone()  # a slanted plane and a step
    image = torch.rand(B, 3, H, W, generator=g)
    K = intrinsics(H, W, f=40.0, B=B)
    w = torch.tensor([[0.0, -1, 0.5], [1, 0, 0], [-0.5, 0, 0]]) * 0.04
    dR = torch.linalg.matrix_exp(w).expand(B, 3, 3)
    dT = 0.05 * torch.randn(B, 3, generator=g)
    for mode in MODES:
        cfg = AugmentConfig(**mode)
        cpu = warp(image, depth, K, dR, dT, cfg=cfg)
        gpu = warp(*(x.cuda() for x in (image, depth, K, dR, dT)), cfg=cfg)
        same = cpu["hole"] == gpu["hole"].cpu()
        assert float(same.float().mean()) > 0.999  # float sums in another order may flip a borderline pixel
        both = ~cpu["hole"] & ~gpu["hole"].cpu()
        assert torch.allclose(cpu["depth"][both], gpu["depth"].cpu()[both], rtol=1e-5)
        m = both[:, None].expand_as(image)
        assert torch.allclose(cpu["image"][m], gpu["image"].cpu()[m], atol=1e-4)
