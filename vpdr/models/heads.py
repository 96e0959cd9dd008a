"""The viewpoint head Phi_vp and the depth head Phi_depth (supplementary A.2), both fed by the HC.

Rotation parametrization of R_hat (``ModelConfig.rotation``):

- ``"6d"`` (default, recommended): the network outputs two 3-vectors, Gram-Schmidt-orthonormalized
  into the first two columns of R_hat (:func:`vpdr.geometry.rotation_6d_to_matrix`, Zhou et al.,
  CVPR 2019). The map from R^6 onto SO(3) is continuous and surjective, so a network can represent
  every rotation without jumps; every 3- or 4-D representation (Euler angles, axis-angle, unit
  quaternions with their q ~ -q double cover) has a discontinuity or singularity somewhere, which
  hurts regression of rotations that cover the whole sphere (objects seen from all around).
- ``"quat"``: a 4-vector normalized to a unit quaternion (XYZW, roma), for comparison.

The output bias starts at the identity rotation so the first steps do not work through the
ill-conditioned Gram-Schmidt of near-zero vectors.
"""

from __future__ import annotations

import math

import roma
import torch
import torch.nn.functional as F
from torch import nn

from vpdr.geometry import rotation_6d_to_matrix
from vpdr.models.backbone import Bottleneck, conv_bn
from vpdr.models.config import ModelConfig


def inverse_softplus(y: float) -> float:
    """x such that softplus(x) = y (y > 0): used to initialize biases of softplus outputs."""
    if y <= 0:
        raise ValueError(f"inverse_softplus: expected y > 0, got {y}")
    return y + math.log(-math.expm1(-y))


class VpDownBlock(nn.Module):
    """Modified 3x3 downsampling residual block of Phi_vp (supp. A.2, fig. "3x3 downsampling block").

    ``out = [relu](conv3x3(relu(bn(conv3x3_s2(x)))) [bn] + skip(x))`` with ``skip`` = 3x3 average
    pooling, stride 2 (and a 1x1 conv + BN when the channel count changes): unlike a standard
    downsampling block, the identity path is kept (pooled) instead of being replaced by a projection.
    ``relu_out=False`` drops the ReLU after the sum (the paper removes it after the final summation
    of Phi_vp, so the pooled features reaching the linear layer are not clipped at 0).

    Shapes: (B, cin, H, W) -> (B, cout, ceil(H/2), ceil(W/2)).
    """

    def __init__(self, cin: int, cout: int, relu_out: bool = True):
        super().__init__()
        self.branch = nn.Sequential(
            conv_bn(cin, cout, 3, 2, 1), nn.ReLU(inplace=True), conv_bn(cout, cout, 3, 1, 1),
        )
        pool = nn.AvgPool2d(3, stride=2, padding=1, count_include_pad=False)
        self.skip = pool if cin == cout else nn.Sequential(pool, conv_bn(cin, cout, 1))
        self.relu_out = relu_out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.branch(x) + self.skip(x)
        return F.relu(y) if self.relu_out else y


def vp_down_blocks(config: ModelConfig) -> nn.Sequential:
    """Phi_vp's three :class:`VpDownBlock` on the hypercolumn: (B, hc_channels, h, w) ->
    (B, vp_channels[-1], h / 8, w / 8), no ReLU after the last sum."""
    c = (config.hc_channels, *config.vp_channels)
    n = len(config.vp_channels)
    return nn.Sequential(*[VpDownBlock(c[i], c[i + 1], relu_out=i < n - 1) for i in range(n)])


def pool_cells(z: torch.Tensor, pool: int) -> torch.Tensor:
    """(B, C, h, w) -> (B, C * pool**2): 1 cell = global average pooling (the paper), a grid keeps the
    layout (``ModelConfig.vp_pool``). The 1-cell mean keeps earlier checkpoints' arithmetic bit for bit."""
    return z.mean(dim=(-2, -1)) if pool == 1 else F.adaptive_avg_pool2d(z, pool).flatten(1)


class ViewpointHead(nn.Module):
    """Phi_vp after the HC: 3 VpDownBlocks -> global average pooling (or a ``vp_pool`` grid) -> linear
    -> pose and sigmas.

    Returns a dict: ``R`` (B, 3, 3) world-to-camera rotation of the global frame, ``T`` (B, 3)
    translation (network units), ``sigma_R`` (B,) and ``sigma_T`` (B,) > 0 (softplus + eps),
    ``rot_raw`` (B, 6 or 4) the unconstrained rotation output.
    """

    def __init__(self, config: ModelConfig):
        super().__init__()
        c = (config.hc_channels, *config.vp_channels)
        self.blocks = vp_down_blocks(config)
        self.rotation = config.rotation
        self.rot_dim = 6 if config.rotation == "6d" else 4
        self.eps = config.sigma_eps
        self.pool = config.vp_pool
        self.fc = nn.Linear(c[-1] * self.pool**2, self.rot_dim + 3 + 2)
        with torch.no_grad():
            b = self.fc.bias
            b.zero_()
            if self.rot_dim == 6:
                b[0], b[4] = 1.0, 1.0  # columns (1,0,0) and (0,1,0): identity
            else:
                b[3] = 1.0  # XYZW identity quaternion
            b[-2:] = inverse_softplus(config.sigma_init - self.eps)

    def forward(self, hc: torch.Tensor) -> dict[str, torch.Tensor]:
        y = self.fc(pool_cells(self.blocks(hc), self.pool))
        rot = y[:, : self.rot_dim]
        if self.rot_dim == 6:
            R = rotation_6d_to_matrix(rot)
        else:
            R = roma.unitquat_to_rotmat(F.normalize(rot, dim=-1))
        sig = F.softplus(y[:, -2:]) + self.eps
        return {"R": R, "T": y[:, self.rot_dim: self.rot_dim + 3], "sigma_R": sig[:, 0],
                "sigma_T": sig[:, 1], "rot_raw": rot}


def zero_insert_conv5x5(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None = None):
    """``conv2d(unpool2x(x), weight, padding=2)`` without materializing the unpooled map.

    Laina et al.'s unpooling puts each input value at the top-left of a 2x2 block of zeros. A 5x5
    convolution over that map only meets non-zero inputs at 3x3, 3x2, 2x3 or 2x2 kernel taps,
    depending on the output pixel's parity, so it equals four small convolutions on ``x``
    interleaved (Laina's "fast up-convolution"), ~4x fewer multiply-adds.

    Args:
        x: (B, Cin, H, W); weight: (Cout, Cin, 5, 5); bias: (Cout,) or None.

    Returns:
        (B, Cout, 2H, 2W).
    """
    if weight.shape[-2:] != (5, 5):
        raise ValueError(f"zero_insert_conv5x5: expected a (Cout, Cin, 5, 5) weight, "
                         f"got {tuple(weight.shape)}")
    B, _, H, W = x.shape
    # Output row 2i uses kernel rows 0, 2, 4 on x rows i-1, i, i+1 (pad 1 above and below);
    # output row 2i+1 uses kernel rows 1, 3 on x rows i, i+1 (pad 1 below). Same for columns.
    taps = {0: (slice(0, 5, 2), (1, 1)), 1: (slice(1, 5, 2), (0, 1))}
    rows = []
    for a in (0, 1):
        cols = []
        for b in (0, 1):
            (sa, pa), (sb, pb) = taps[a], taps[b]
            xp = F.pad(x, (pb[0], pb[1], pa[0], pa[1]))
            cols.append(F.conv2d(xp, weight[:, :, sa, sb], bias))
        rows.append(torch.stack(cols, dim=-1))  # (B, Cout, H, W, 2)
    y = torch.stack(rows, dim=3)  # (B, Cout, H, 2, W, 2): index (i, a, j, b) -> pixel (2i+a, 2j+b)
    return y.reshape(B, -1, 2 * H, 2 * W)


class UpProjection(nn.Module):
    """Laina et al. (3DV 2016) up-projection: 2x unpooling, then
    ``relu(bn(conv3x3(relu(bn(conv5x5(u))))) + bn(conv5x5'(u)))`` with u the unpooled input.

    The two 5x5 convs share their input and are computed as one (2 Cout outputs) by
    :func:`zero_insert_conv5x5`.

    Shapes: (B, cin, H, W) -> (B, cout, 2H, 2W).
    """

    def __init__(self, cin: int, cout: int):
        super().__init__()
        self.cout = cout
        self.weight5 = nn.Parameter(torch.empty(2 * cout, cin, 5, 5))
        nn.init.kaiming_normal_(self.weight5, mode="fan_out", nonlinearity="relu")
        self.bn5 = nn.BatchNorm2d(2 * cout)  # = one BN per branch (BN is per channel)
        self.conv3 = conv_bn(cout, cout, 3, 1, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        u = self.bn5(zero_insert_conv5x5(x, self.weight5))
        main, proj = u[:, : self.cout], u[:, self.cout:]
        return F.relu(self.conv3(F.relu(main)) + proj)


class DepthHead(nn.Module):
    """Phi_depth after the HC: 2 bottleneck residual blocks -> up-projections -> 1x1 convs.

    With the HC at stride 4 and two 2x up-projections the last map (64 channels in the paper preset)
    is at input resolution; otherwise it is bilinearly resized to it. An optional dropout before the
    1x1 convs serves the BerHu-Net baseline's Monte-Carlo dropout.

    Returns a dict: ``depth`` (B, H, W) > 0 (softplus, network units) and ``sigma_depth`` (B, H, W) > 0
    (softplus + eps), the Laplace scale of each pixel's depth.
    """

    def __init__(self, config: ModelConfig):
        super().__init__()
        c = config.hc_channels
        self.res = nn.Sequential(*[Bottleneck(c, max(c // 4, 1), c) for _ in range(config.depth_res_blocks)])
        ups, cin = [], c
        for cout in config.depth_channels:
            ups.append(UpProjection(cin, cout))
            cin = cout
        self.up = nn.Sequential(*ups)
        self.size = (config.height, config.width)
        self.dropout = nn.Dropout(config.depth_dropout) if config.depth_dropout > 0 else nn.Identity()
        self.out = nn.Conv2d(cin, 2, 1)  # channel 0: depth, channel 1: confidence (sigma)
        self.eps = config.sigma_eps
        with torch.no_grad():
            self.out.weight.mul_(0.1)
            self.out.bias.copy_(torch.tensor([inverse_softplus(config.depth_init),
                                              inverse_softplus(config.sigma_init - config.sigma_eps)]))

    def forward(self, hc: torch.Tensor) -> dict[str, torch.Tensor]:
        f = self.up(self.res(hc))
        if tuple(f.shape[-2:]) != self.size:
            f = F.interpolate(f, size=self.size, mode="bilinear", align_corners=False)
        y = self.out(self.dropout(f))
        return {"depth": F.softplus(y[:, 0]), "sigma_depth": F.softplus(y[:, 1]) + self.eps}
