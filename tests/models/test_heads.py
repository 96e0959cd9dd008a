import math

import pytest
import torch
import torch.nn.functional as F

from vpdr.models import DepthHead, UpProjection, ViewpointHead, VpDownBlock, zero_insert_conv5x5
from vpdr.models.heads import inverse_softplus


def unpool(x):
    """Laina's unpooling, written naively: each value at the top-left of a 2x2 block of zeros."""
    B, C, H, W = x.shape
    u = x.new_zeros(B, C, 2 * H, 2 * W)
    u[..., ::2, ::2] = x
    return u


@pytest.mark.parametrize("H, W", [(3, 4), (5, 5), (1, 2)])
def test_fast_up_convolution_equals_conv_on_unpooled_map(H, W):
    g = torch.Generator().manual_seed(0)
    x = torch.randn(2, 3, H, W, generator=g, dtype=torch.float64)
    w = torch.randn(4, 3, 5, 5, generator=g, dtype=torch.float64)
    b = torch.randn(4, generator=g, dtype=torch.float64)
    torch.testing.assert_close(zero_insert_conv5x5(x, w, b), F.conv2d(unpool(x), w, b, padding=2),
                               rtol=1e-12, atol=1e-12)


def test_up_projection_doubles_resolution():
    y = UpProjection(8, 4)(torch.randn(2, 8, 5, 7))
    assert tuple(y.shape) == (2, 4, 10, 14)
    assert (y >= 0).all()  # ends with a ReLU


def test_vp_block_keeps_a_pooled_identity_and_no_relu_at_the_end():
    torch.manual_seed(0)
    blk = VpDownBlock(6, 6, relu_out=False).eval()
    x = torch.randn(2, 6, 7, 9)
    y = blk(x)
    assert tuple(y.shape) == (2, 6, 4, 5)
    assert (y < 0).any()  # no ReLU after the sum
    with torch.no_grad():  # kill the conv branch: what remains is the skip, a 3x3 average pooling
        blk.branch[-1][1].weight.zero_()
        blk.branch[-1][1].bias.zero_()
    torch.testing.assert_close(blk(x), F.avg_pool2d(x, 3, 2, 1, count_include_pad=False))
    assert (VpDownBlock(6, 12)(x) >= 0).all()  # inner blocks keep their ReLU


@pytest.mark.parametrize("rotation", ["6d", "quat"])
def test_viewpoint_head_outputs_rotations_and_positive_sigmas(rotation, make_config):
    cfg = make_config(rotation=rotation)
    head = ViewpointHead(cfg).eval()
    out = head(torch.randn(3, cfg.hc_channels, 8, 10))
    R = out["R"]
    torch.testing.assert_close(R @ R.transpose(1, 2), torch.eye(3).expand(3, 3, 3), atol=1e-5, rtol=0)
    torch.testing.assert_close(torch.linalg.det(R), torch.ones(3), atol=1e-5, rtol=0)
    assert tuple(out["T"].shape) == (3, 3) and (out["sigma_R"] > 0).all() and (out["sigma_T"] > 0).all()
    with torch.no_grad():
        head.fc.weight.zero_()  # bias alone: identity rotation and sigma_init
    out = head(torch.randn(3, cfg.hc_channels, 8, 10))
    torch.testing.assert_close(out["R"], torch.eye(3).expand(3, 3, 3))
    torch.testing.assert_close(out["sigma_R"], torch.full((3,), cfg.sigma_init))


def test_viewpoint_head_grid_pooling_sees_where_things_are(make_config):
    """vp_pool 1 (the paper) averages the last map away; a 3x3 grid tells a feature on the left of
    the crop from the same feature on the right (a car facing left or right)."""
    x = torch.zeros(2, 16, 24, 24)
    x[0, :, :, :8] = 1.0  # the same blob, left ...
    x[1, :, :, -8:] = 1.0  # ... and right
    outs = {}
    for pool in (1, 3):
        torch.manual_seed(0)
        head = ViewpointHead(make_config(vp_pool=pool)).eval()
        assert head.fc.in_features == 16 * pool**2
        with torch.no_grad():
            head.blocks = torch.nn.Identity()  # the pooling alone
            outs[pool] = head(x)["rot_raw"]
    torch.testing.assert_close(outs[1][0], outs[1][1])
    assert (outs[3][0] - outs[3][1]).abs().max() > 1e-3
    with pytest.raises(ValueError, match="vp_pool"):
        make_config(vp_pool=0)


@pytest.mark.parametrize("H, W", [(32, 40), (30, 38)])
def test_depth_head_full_resolution_positive(H, W, make_config):
    cfg = make_config(height=H, width=W, hc_size=(8, 10), depth_dropout=0.5)
    head = DepthHead(cfg).eval()
    out = head(torch.randn(2, cfg.hc_channels, 8, 10))
    assert tuple(out["depth"].shape) == (2, H, W) and tuple(out["sigma_depth"].shape) == (2, H, W)
    assert (out["depth"] > 0).all() and (out["sigma_depth"] >= cfg.sigma_eps).all()
    head.train()  # MC dropout: two passes differ
    x = torch.randn(1, cfg.hc_channels, 8, 10)
    assert not torch.equal(head(x)["depth"], head(x)["depth"])


def test_inverse_softplus():
    for y in (1e-3, 0.5, 1.0, 30.0):
        assert F.softplus(torch.tensor(inverse_softplus(y), dtype=torch.float64)).item() == pytest.approx(y)
    assert math.isclose(inverse_softplus(math.log(2.0)), 0.0, abs_tol=1e-12)
