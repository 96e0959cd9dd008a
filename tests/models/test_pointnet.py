import torch
import torch.nn.functional as F

from vpdr.models import PointCloudHead, sample_at_pixels


def test_sampling_follows_opencv_pixel_centres():
    # A linear ramp over a 32x40 image, area-downsampled 4x like a stride-4 feature map: bilinear
    # sampling at pixel (u, v) must give back the ramp's value there (exact between the outermost
    # feature centres, 1.5 px from the border); a half-pixel convention error would shift it.
    H, W = 32, 40
    v, u = torch.meshgrid(torch.arange(H, dtype=torch.float64), torch.arange(W, dtype=torch.float64),
                          indexing="ij")
    ramp = torch.stack([2.0 * u + 1.0, -3.0 * v + 0.5 * u])[None]  # (1, 2, H, W)
    feat = F.avg_pool2d(ramp, 4)  # (1, 2, 8, 10)
    g = torch.Generator().manual_seed(0)
    uv = torch.stack([torch.rand(100, generator=g, dtype=torch.float64) * (W - 4) + 1.5,
                      torch.rand(100, generator=g, dtype=torch.float64) * (H - 4) + 1.5], -1)[None]
    a = sample_at_pixels(feat, uv, (H, W))
    expect = torch.stack([2.0 * uv[..., 0] + 1.0, -3.0 * uv[..., 1] + 0.5 * uv[..., 0]], -1)
    torch.testing.assert_close(a, expect, rtol=0, atol=1e-10)


def test_sampling_is_differentiable_in_the_features():
    feat = torch.randn(1, 3, 4, 5, dtype=torch.float64, requires_grad=True)
    uv = torch.tensor([[[3.3, 4.1], [10.0, 7.5]]], dtype=torch.float64)
    assert torch.autograd.gradcheck(lambda f: sample_at_pixels(f, uv, (16, 20)), (feat,))


def _head(make_config):
    torch.manual_seed(0)
    return PointCloudHead(make_config()).eval()


def test_pooling_ignores_order_and_point_count(make_config):
    head = _head(make_config)
    p, a = torch.randn(2, 40, 3), torch.randn(2, 40, 16)
    out = head(p, a)
    perm = torch.randperm(40)
    torch.testing.assert_close(head(p[:, perm], a[:, perm])["S"], out["S"])
    # max + mean pooling: every point twice gives the same cloud (a sum pooling would not)
    torch.testing.assert_close(head(p.repeat(1, 2, 1), a.repeat(1, 2, 1))["delta"], out["delta"])
    # masked points do not count
    mask = torch.ones(2, 50, dtype=torch.bool)
    mask[:, 40:] = False
    p_pad, a_pad = torch.cat([p, 1e3 * torch.randn(2, 10, 3)], 1), torch.cat([a, torch.randn(2, 10, 16)], 1)
    out_m = head(p_pad, a_pad, mask)
    torch.testing.assert_close(out_m["S"], out["S"])


def test_masses_sum_to_one_and_bias_init_gives_the_mean_cloud(make_config):
    head = _head(make_config)
    mean_cloud = torch.randn(32, 3)
    head.init_support_bias(mean_cloud)
    out = head(torch.randn(3, 20, 3), torch.randn(3, 20, 16))
    assert tuple(out["S"].shape) == (3, 32, 3) and tuple(out["delta"].shape) == (3, 32)
    torch.testing.assert_close(out["delta"].sum(-1), torch.ones(3))
    assert (out["S"] - mean_cloud).abs().max() < 0.05  # small initial weights: starts at the mean shape
    try:
        head.init_support_bias(torch.zeros(31, 3))
    except ValueError as e:
        assert "(32, 3)" in str(e)
    else:
        raise AssertionError("wrong shape accepted")
