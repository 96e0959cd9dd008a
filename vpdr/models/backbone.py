"""The VpDR-Net trunk: a ResNet-50 variant (res2..res4) and the hypercolumn (HC) built on it.

:func:`build_trunk` picks the trunk named by ``ModelConfig.trunk``: this ResNet variant or the
ImageNet EfficientNet-Lite0 of :mod:`vpdr.models.efficientnet`. Both return the same three keys
``res2``, ``res3``, ``res4`` = the stride-4, stride-8, stride-16 stage outputs, and ``.channels``.

Supplementary A.2: "we first replace all 1x1 downsampling filters with full 2x2 convolutions", then
res2d, res3d, res4d are bilinearly resized to a fixed size and summed. The paper used Caffe's
ResNet-50, where the stride-2 sits in the first 1x1 conv of a stage's first block (branch2a) and in
its 1x1 projection shortcut (branch1); both become 2x2 stride-2 convolutions here, so every input
pixel of a 2x2 cell contributes (a 1x1 stride-2 filter ignores 3 pixels out of 4).

Caffe's ResNet-50 names its blocks res2a-c, res3a-d, res4a-f, so "res2d" does not exist; we read
"res2d, res3d, res4d" as the outputs of the stages res2, res3, res4 (their last blocks). res5 is not
built: nothing uses it.

Written by hand because torchvision does not import beside torch 2.13 here; the blocks are the
textbook ones (He et al. 2016) apart from the 2x2 filters.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from vpdr.models.config import ModelConfig
from vpdr.models.efficientnet import EfficientNetLite0Trunk


def normalize_intensity(image: torch.Tensor, eps: float = 0.05) -> torch.Tensor:
    """Each pixel's colour at a fixed intensity: ``image / (mean over channels + eps) * 0.5``.

    Lambertian shading and cast shadows scale a pixel's three channels by one factor (white light),
    so this removes them and keeps the surface's colour (its chromaticity) and the outline. Why: the
    sun's direction is fixed within a video and random across videos, so shading is a cue stage 1
    can tie its frame to, one frame per video (``benchmarks/bench_frame_cues.py``; measured: this
    division does not remove that cue, README). Grey pixels go to 0.5 (dark ones less: ``eps`` keeps
    near-black pixels, sensor noise, from being blown up).

    Args:
        image: (B, 3, H, W) in [0, 1].

    Returns:
        (B, 3, H, W), 0.5 on average over the channels of bright pixels; saturated colours exceed 1.
    """
    return image * (0.5 / (image.mean(dim=1, keepdim=True) + eps))


def conv_bn(cin: int, cout: int, k: int, stride: int = 1, padding: int = 0) -> nn.Sequential:
    """Convolution (no bias: BN follows) + BatchNorm."""
    return nn.Sequential(nn.Conv2d(cin, cout, k, stride, padding, bias=False), nn.BatchNorm2d(cout))


class Bottleneck(nn.Module):
    """ResNet bottleneck ``x -> relu(x' + F(x))`` with F = 1x1 -> 3x3 -> 1x1 (channels w, w, expansion w).

    With ``stride=2`` the first conv of F and the projection shortcut are 2x2 stride-2 convolutions
    (supp. A.2) instead of ResNet's 1x1 stride-2 ones.

    Args:
        cin: input channels; width: bottleneck width w; cout: output channels; stride: 1 or 2.

    Shapes: (B, cin, H, W) -> (B, cout, H // stride, W // stride).
    """

    def __init__(self, cin: int, width: int, cout: int, stride: int = 1):
        super().__init__()
        if stride not in (1, 2):
            raise ValueError(f"Bottleneck: stride must be 1 or 2, got {stride}")
        k = 2 if stride == 2 else 1
        self.branch = nn.Sequential(
            conv_bn(cin, width, k, stride), nn.ReLU(inplace=True),
            conv_bn(width, width, 3, 1, 1), nn.ReLU(inplace=True),
            conv_bn(width, cout, 1),
        )
        # Start each residual branch at zero so the block is the identity (or projection) at init:
        # helps training from scratch (Goyal et al. 2017); there are no ImageNet weights here.
        nn.init.zeros_(self.branch[-1][1].weight)
        self.shortcut = conv_bn(cin, cout, k, stride) if (stride != 1 or cin != cout) else nn.Identity()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.shortcut(x) + self.branch(x))


class ResNetTrunk(nn.Module):
    """ResNet-50-style trunk up to res4.

    Stem: 7x7 stride-2 conv, BN, ReLU, 3x3 stride-2 max pool (stride 4). Stages res2 (stride 1),
    res3 and res4 (stride 2 each) of ``config.blocks`` bottlenecks with widths ``base_width * 2^s``.

    Shapes: image (B, 3, H, W) -> dict ``res2`` (B, 4w, H/4, W/4), ``res3`` (B, 8w, H/8, W/8),
    ``res4`` (B, 16w, H/16, W/16) with w = base_width and expansion 4 (sizes rounded down).
    """

    def __init__(self, config: ModelConfig):
        super().__init__()
        w, e = config.base_width, config.expansion
        self.stem = nn.Sequential(
            conv_bn(3, w, 7, 2, 3), nn.ReLU(inplace=True), nn.MaxPool2d(3, 2, 1),
        )
        stages, cin = [], w
        for s, n in enumerate(config.blocks):
            width = w * 2**s
            cout = width * e
            blocks = [Bottleneck(cin, width, cout, stride=1 if s == 0 else 2)]
            blocks += [Bottleneck(cout, width, cout) for _ in range(n - 1)]
            stages.append(nn.Sequential(*blocks))
            cin = cout
        self.res2, self.res3, self.res4 = stages
        self.channels = tuple(w * 2**s * e for s in range(3))
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        r2 = self.res2(self.stem(x))
        r3 = self.res3(r2)
        r4 = self.res4(r3)
        return {"res2": r2, "res3": r3, "res4": r4}


def build_trunk(config: ModelConfig, load_pretrained: bool = True) -> nn.Module:
    """The trunk ``config.trunk`` names: :class:`ResNetTrunk` or :class:`EfficientNetLite0Trunk`.

    Args:
        load_pretrained: read the ImageNet weights when ``config.trunk_pretrained``; False skips the
            read (and leaves the trunk at its random init) for a caller that loads a checkpoint next.

    Returns:
        a module with ``channels`` (3 ints) whose forward maps the normalized image (B, 3, H, W) to
        ``{"res2", "res3", "res4"}``, the stride-4/8/16 stage outputs.
    """
    if config.trunk == "efficientnet_lite0":
        return EfficientNetLite0Trunk(pretrained=load_pretrained and config.trunk_pretrained)
    if config.trunk == "resnet_variant":
        return ResNetTrunk(config)
    raise ValueError(f"build_trunk: unknown trunk {config.trunk!r}")


class Hypercolumn(nn.Module):
    """HC = sum over res2, res3, res4 of bilinear_resize(conv1x1(feature), size).

    ``res2``/``res3``/``res4`` are the trunk's stride-4/8/16 stage outputs (ResNet's names; the
    EfficientNet trunk returns its stages under the same keys).

    The 1x1 convs bring the three stages to a common channel count so they can be summed.
    ``align_corners=False`` keeps pixel centres aligned across resolutions, which is also what
    :func:`vpdr.models.pointnet.sample_at_pixels` assumes when it samples HC at image pixels.

    Shapes: dict of (B, C_s, H_s, W_s) -> (B, channels, size[0], size[1]).
    """

    def __init__(self, in_channels: tuple[int, int, int], channels: int, size: tuple[int, int]):
        super().__init__()
        self.size = tuple(size)
        self.proj = nn.ModuleList([nn.Conv2d(c, channels, 1) for c in in_channels])

    def forward(self, feats: dict[str, torch.Tensor]) -> torch.Tensor:
        out = 0
        for proj, key in zip(self.proj, ("res2", "res3", "res4"), strict=True):
            f = proj(feats[key])
            if tuple(f.shape[-2:]) != self.size:
                f = F.interpolate(f, size=self.size, mode="bilinear", align_corners=False)
            out = out + f
        return out
