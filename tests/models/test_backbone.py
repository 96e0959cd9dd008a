import torch
import torch.nn.functional as F
from torch import nn

from vpdr.models import Bottleneck, Hypercolumn, ModelConfig, ResNetTrunk


def test_trunk_shapes_toy():
    trunk = ResNetTrunk(ModelConfig()).eval()
    f = trunk(torch.rand(2, 3, 60, 80))
    assert tuple(f["res2"].shape) == (2, 64, 15, 20)
    assert tuple(f["res3"].shape) == (2, 128, 7, 10)
    assert tuple(f["res4"].shape) == (2, 256, 3, 5)


def test_paper_trunk_channels_and_no_1x1_strided_filters():
    trunk = ResNetTrunk(ModelConfig.paper())
    assert trunk.channels == (256, 512, 1024)
    assert [len(s) for s in (trunk.res2, trunk.res3, trunk.res4)] == [3, 4, 6]
    strided = [m for m in trunk.modules() if isinstance(m, nn.Conv2d) and m.stride == (2, 2)]
    # stem 7x7 + (branch2a + shortcut) of res3a and res4a, all at least 2x2
    assert len(strided) == 5
    assert all(m.kernel_size[0] >= 2 and m.kernel_size[1] >= 2 for m in strided)
    assert sum(m.kernel_size == (2, 2) for m in strided) == 4


def test_2x2_downsampling_sees_every_pixel_of_a_cell():
    torch.manual_seed(0)
    blk = Bottleneck(4, 4, 8, stride=2).eval()
    x = torch.randn(1, 4, 8, 8)
    y0 = blk(x)
    for dv, du in [(0, 0), (0, 1), (1, 0), (1, 1)]:  # a 1x1 stride-2 filter would miss 3 of these
        x1 = x.clone()
        x1[..., dv, du] += 5.0
        assert (blk(x1) - y0)[..., 0, 0].abs().max() > 1e-3


def test_hypercolumn_is_sum_of_resized_projections():
    torch.manual_seed(0)
    hc = Hypercolumn((4, 6, 8), 5, (6, 8))
    feats = {"res2": torch.randn(2, 4, 6, 8), "res3": torch.randn(2, 6, 3, 4),
             "res4": torch.randn(2, 8, 2, 2)}
    out = hc(feats)
    expect = hc.proj[0](feats["res2"])
    for p, k in zip(hc.proj[1:], ("res3", "res4"), strict=True):
        expect = expect + F.interpolate(p(feats[k]), size=(6, 8), mode="bilinear", align_corners=False)
    assert tuple(out.shape) == (2, 5, 6, 8)
    torch.testing.assert_close(out, expect)
