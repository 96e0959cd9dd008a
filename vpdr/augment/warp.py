"""Forward warping of (image, depth) to a new camera by z-buffered splatting (DIBR).

Every valid source pixel is back-projected with K and its depth, moved by the camera motion
``(dR, dT)`` (``p_new = dR p_cam + dT``, see :mod:`vpdr.augment.perturb`), projected with the same K
and splatted onto the target pixel grid: to its nearest pixel or to the 2x2 pixels around it with
bilinear weights. A z-buffer (``scatter_reduce`` ``amin``) keeps, per target pixel, the nearest
surface; samples within a small relative depth band of it are blended by splat weight (or, with
``blend_tolerance = 0``, the single nearest sample wins, ties going to the smallest source pixel
index). Target pixels that receive nothing are holes: they keep ``hole_value`` and are marked.

Everything is batched tensor code (no Python loop over pixels); it runs on the CPU or a GPU.
PyTorch has no forward-splatting z-buffer operator (``grid_sample`` is a backward warp), so it is
written here with ``scatter_reduce`` / ``index_add_``. On a GPU, ``index_add_`` sums floats in a
non-deterministic order (last-bit differences); the CPU is deterministic.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from vpdr.augment.config import AugmentConfig
from vpdr.geometry import depth_to_points, project, transform_points

# Warped pixel positions are rounded to 1/256 pixel, so that last-bit float noise of the
# back-projection / projection round trip cannot change which pixels receive a sample (an identity
# warp then lands exactly on pixel centres and returns the input bit for bit).
_SUBPIXEL = 256.0
# A warped point that got more than 20x closer than it was is the camera passing through the scene.
_NEAR_RATIO = 0.05


def _check(image, depth, K, dR, dT, valid):
    if image.ndim != 4:
        raise ValueError(f"image: expected (B, C, H, W), got {tuple(image.shape)}")
    B, _, H, W = image.shape
    for name, x, shape in (("depth", depth, (B, H, W)), ("K", K, (B, 3, 3)), ("dR", dR, (B, 3, 3)),
                           ("dT", dT, (B, 3))):
        if tuple(x.shape) != shape:
            raise ValueError(f"{name}: expected {shape}, got {tuple(x.shape)}")
    if valid is not None and tuple(valid.shape) != (B, H, W):
        raise ValueError(f"valid: expected {(B, H, W)}, got {tuple(valid.shape)}")
    if not image.is_floating_point():
        raise ValueError(f"image: expected a floating-point tensor, got {image.dtype}")


def warp(image: torch.Tensor, depth: torch.Tensor, K: torch.Tensor, dR: torch.Tensor, dT: torch.Tensor,
         valid: torch.Tensor | None = None, cfg: AugmentConfig | None = None) -> dict[str, torch.Tensor]:
    """Forward-warp images and depth maps to the cameras moved by ``(dR, dT)``.

    Args:
        image: (B, C, H, W) float; any channels (RGB, plus e.g. a depth confidence to carry along).
        depth: (B, H, W) z-depth of the source view (any unit); 0 or non-finite = no depth.
        K: (B, 3, 3) intrinsics (OpenCV pixel centres), shared by source and target view.
        dR: (B, 3, 3), dT: (B, 3) camera motion: ``p_new = dR p_cam + dT`` (same unit as depth).
        valid: optional (B, H, W) bool: source pixels to use (default: every pixel with depth).
        cfg: splatting options (``splat``, ``blend_tolerance``, ``min_weight``, ``fill_cracks``,
            ``crack_*``, ``hole_value``); default ``AugmentConfig()``.

    Returns:
        dict with ``image`` (B, C, H, W) the warped image, ``depth`` (B, H, W) the warped z-depth in
        the new camera (0 at holes), ``hole`` (B, H, W) bool target pixels that received no sample
        (and were not filled as cracks), ``weight`` (B, H, W) the summed splat weight per pixel
        (after crack filling, filled cracks get 1).
    """
    cfg = cfg or AugmentConfig()
    _check(image, depth, K, dR, dT, valid)
    B, C, H, W = image.shape
    HW = H * W
    dev = image.device
    gdt = torch.float64 if depth.dtype == torch.float64 else torch.float32

    d = depth.to(gdt)
    ok = torch.isfinite(d) & (d > 0)
    if valid is not None:
        ok &= valid.bool()
    d = torch.where(ok, d, torch.zeros((), dtype=gdt, device=dev))
    X = depth_to_points(d, K.to(gdt)).reshape(B, HW, 3)
    Xn = transform_points(dR.to(gdt), dT.to(gdt), X)
    uv, z = project(K.to(gdt), Xn)  # (B, HW, 2), (B, HW)
    ok = ok.reshape(B, HW) & (z > _NEAR_RATIO * d.reshape(B, HW))
    # far outside the image or invalid: park at -10 (never in bounds) before any integer maths
    inside = ok & (uv.abs() < 4 * (H + W)).all(-1)
    uv = torch.where(inside[..., None], torch.round(uv * _SUBPIXEL) / _SUBPIXEL,
                     torch.full((), -10.0, dtype=gdt, device=dev))

    # --- candidates: (B, HW, k) target pixel, weight --------------------------------------------
    if cfg.splat == "nearest":
        tu = torch.round(uv[..., 0:1])  # half to even: deterministic
        tv = torch.round(uv[..., 1:2])
        w = torch.ones_like(tu)
    else:
        u0, v0 = torch.floor(uv[..., 0]), torch.floor(uv[..., 1])
        fu, fv = uv[..., 0] - u0, uv[..., 1] - v0
        tu = torch.stack([u0, u0 + 1, u0, u0 + 1], dim=-1)
        tv = torch.stack([v0, v0, v0 + 1, v0 + 1], dim=-1)
        w = torch.stack([(1 - fu) * (1 - fv), fu * (1 - fv), (1 - fu) * fv, fu * fv], dim=-1)
    k = tu.shape[-1]
    keep = (inside[..., None] & (tu >= 0) & (tu < W) & (tv >= 0) & (tv < H) & (w > 0)
            & (w >= cfg.min_weight))
    boff = (torch.arange(B, device=dev) * HW)[:, None, None]
    tgt = (boff + tv.long().clamp(0, H - 1) * W + tu.long().clamp(0, W - 1))[keep]  # flat target index
    src = (boff + torch.arange(HW, device=dev)[None, :, None]).expand(B, HW, k)[keep]  # flat source
    zc = z[..., None].expand(B, HW, k)[keep]
    wc = w[keep]

    # --- z-buffer ------------------------------------------------------------------------------
    zmin = torch.full((B * HW,), torch.inf, dtype=gdt, device=dev)
    zmin.scatter_reduce_(0, tgt, zc, reduce="amin", include_self=True)
    img_flat = image.permute(0, 2, 3, 1).reshape(B * HW, C)
    if cfg.blend_tolerance > 0:
        front = zc <= zmin[tgt] * (1.0 + cfg.blend_tolerance)
        tgt, src, zc, wc = tgt[front], src[front], zc[front], wc[front]
        wsum = torch.zeros(B * HW, dtype=gdt, device=dev).index_add_(0, tgt, wc)
        zacc = torch.zeros(B * HW, dtype=gdt, device=dev).index_add_(0, tgt, wc * zc)
        cacc = torch.zeros(B * HW, C, dtype=gdt, device=dev).index_add_(
            0, tgt, wc[:, None] * img_flat[src].to(gdt))
        hole = wsum <= 0
        den = torch.where(hole, torch.ones_like(wsum), wsum)
        out_z = zacc / den
        out_c = cacc / den[:, None]
    else:
        # winner takes all: the nearest depth, then the smallest source index (deterministic ties)
        at_min = zc == zmin[tgt]
        big = B * HW
        win = torch.full((B * HW,), big, dtype=torch.long, device=dev)
        win.scatter_reduce_(0, tgt[at_min], src[at_min], reduce="amin", include_self=True)
        hole = win == big
        wsum = torch.zeros(B * HW, dtype=gdt, device=dev).index_add_(0, tgt, wc)
        ws = win.clamp_max(big - 1)
        out_z = zmin.clone()
        out_c = img_flat[ws].to(gdt)
    out_z = torch.where(hole, torch.zeros_like(out_z), out_z)
    out_c = torch.where(hole[:, None], torch.full_like(out_c, cfg.hole_value), out_c)

    out = {
        "image": out_c.reshape(B, H, W, C).permute(0, 3, 1, 2).to(image.dtype).contiguous(),
        "depth": out_z.reshape(B, H, W).to(depth.dtype if depth.is_floating_point() else gdt),
        "hole": hole.reshape(B, H, W),
        "weight": torch.where(hole, torch.zeros_like(wsum), wsum).reshape(B, H, W).to(gdt),
    }
    if cfg.fill_cracks:
        out = fill_cracks(out, cfg)
    return out


def fill_cracks(warped: dict[str, torch.Tensor], cfg: AugmentConfig) -> dict[str, torch.Tensor]:
    """Fill 1-pixel cracks inside surfaces of a warped view (one pass).

    A hole pixel is filled, with the mean colour and depth of its non-hole 3x3 neighbours, only if
    at least ``cfg.crack_min_neighbours`` of its 8 neighbours are non-hole and their depths agree:
    ``z_max - z_min <= cfg.crack_tolerance * z_min``. Everything else stays a hole.

    Args:
        warped: dict of :func:`warp` (``image`` (B, C, H, W), ``depth``, ``hole``, ``weight``).
        cfg: the crack options.

    Returns:
        a new dict with the same keys.
    """
    img, z, hole = warped["image"], warped["depth"], warped["hole"]
    B, C, H, W = img.shape
    have = (~hole).to(z.dtype)
    # 8 neighbours by padded slicing (cheaper than unfold: only (B, H, W) maps per neighbour)
    zp = F.pad(z[:, None], (1, 1, 1, 1))[:, 0]
    hp = F.pad(have[:, None], (1, 1, 1, 1))[:, 0]
    ip = F.pad(img, (1, 1, 1, 1))
    cnt = torch.zeros_like(z)
    zsum = torch.zeros_like(z)
    csum = torch.zeros_like(img)
    zlo = torch.full_like(z, torch.inf)
    zhi = torch.full_like(z, -torch.inf)
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):  # 9 shifts of whole maps, not a loop over pixels
            if dy == 1 and dx == 1:
                continue
            zn = zp[:, dy:dy + H, dx:dx + W]
            hn = hp[:, dy:dy + H, dx:dx + W]
            m = hn > 0
            cnt += hn
            zsum += zn * hn
            csum += ip[:, :, dy:dy + H, dx:dx + W] * hn[:, None]
            zlo = torch.where(m, torch.minimum(zlo, zn), zlo)
            zhi = torch.where(m, torch.maximum(zhi, zn), zhi)
    fill = hole & (cnt >= cfg.crack_min_neighbours) & (zhi - zlo <= cfg.crack_tolerance * zlo)
    den = cnt.clamp_min(1)
    return {
        "image": torch.where(fill[:, None], csum / den[:, None], img),
        "depth": torch.where(fill, zsum / den, z),
        "hole": hole & ~fill,
        "weight": torch.where(fill, torch.ones_like(warped["weight"]), warped["weight"]),
    }
