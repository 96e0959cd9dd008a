"""Forward warping of (image, depth) to a new camera by z-buffered splatting (DIBR).

Every valid source pixel is back-projected with K and its depth, moved by the camera motion
``(dR, dT)`` (``p_new = dR p_cam + dT``, see :mod:`vpdr.augment.perturb`), projected with the same K
and splatted onto the target pixel grid: to its nearest pixel or to the 2x2 pixels around it with
bilinear weights. A z-buffer (``scatter_reduce`` ``amin``) keeps, per target pixel, the nearest
surface; samples within a small relative depth band of it are blended by splat weight (or, with
``blend_tolerance = 0``, the single nearest sample wins, ties going to the smallest source pixel
index). Target pixels that receive nothing are holes: they keep ``hole_value`` and are marked.

Colour (``cfg.colour``):

- ``"splat"``: the colours of the winning samples, blended like their depths;
- ``"backward"`` (default): the warped depth of a target pixel is back-projected, moved back into
  the source camera and the source image is sampled there bilinearly, using only the source pixels
  whose depth agrees with it (so no colour leaks across depth edges). It is sharper than blending
  splats (a splat blend is a weaker interpolator than bilinear sampling) and holes stay exactly
  the holes of the z-buffered depth.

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


def _to_pixels(K, X, ok, H, W):
    """Project (B, N, 3) points; returns quantized uv (B, N, 2), z (B, N) and in-range mask."""
    uv, z = project(K, X)
    # behind the camera, non-finite, or far outside the image: park at -10 (never in bounds)
    # before any integer maths (the comparisons are False for NaN)
    lim = 4 * (H + W)
    ok = ok & (z > 0) & (uv[..., 0].abs() < lim) & (uv[..., 1].abs() < lim)
    uv = torch.where(ok[..., None], torch.round(uv * _SUBPIXEL) / _SUBPIXEL, torch.full_like(uv, -10.0))
    return uv, z, ok


def _target_depth_gradient(uv, z, ok, max_rel_step: float = 0.5):
    """Depth gradient (dz/du, dz/dv) in target pixels of every warped source sample.

    From the warped positions and depths of the source pixel's horizontal and vertical neighbours:
    per direction the one-sided difference with the smaller depth change is used (so a depth edge
    on one side does not leak in), then ``[dz_x, dz_y] = grad J`` with ``J`` the 2x2 Jacobian of the
    warped positions is solved. Samples without valid neighbours, with a singular ``J``, or whose
    depth changes by more than ``max_rel_step`` of itself per pixel get a zero gradient.

    Args:
        uv: (B, H, W, 2) warped positions; z: (B, H, W) warped depths; ok: (B, H, W) valid samples.

    Returns:
        (gu, gv): (B, H, W) each.
    """
    big = torch.full((), torch.inf, dtype=z.dtype, device=z.device)

    def diffs(dim):
        # one-sided differences along dim (2 = source x, 1 = source y); F pads keep the shape
        n = z.shape[dim]
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[dim], hi[dim] = slice(0, n - 1), slice(1, n)
        lo, hi = tuple(lo), tuple(hi)
        dz = torch.zeros_like(z)
        dz_b = torch.zeros_like(z)
        du = torch.zeros_like(uv)
        du_b = torch.zeros_like(uv)
        ok_f = torch.zeros_like(ok)
        ok_b = torch.zeros_like(ok)
        step_z, step_uv, step_ok = z[hi] - z[lo], uv[hi] - uv[lo], ok[hi] & ok[lo]
        dz[lo], du[lo], ok_f[lo] = step_z, step_uv, step_ok  # forward: to the next pixel
        dz_b[hi], du_b[hi], ok_b[hi] = step_z, step_uv, step_ok  # backward: from the previous one
        af = torch.where(ok_f, dz.abs(), big)
        ab = torch.where(ok_b, dz_b.abs(), big)
        use_f = af <= ab
        return (torch.where(use_f, dz, dz_b), torch.where(use_f[..., None], du, du_b),
                torch.minimum(af, ab) <= max_rel_step * z)

    dzx, dux, okx = diffs(2)
    dzy, duy, oky = diffs(1)
    # J = [[du_x, du_y], [dv_x, dv_y]] (columns: source x and y steps); grad J = [dz_x, dz_y]
    a, b, c, d = dux[..., 0], duy[..., 0], dux[..., 1], duy[..., 1]
    det = a * d - b * c
    good = ok & okx & oky & (det.abs() > 1e-3)
    inv = torch.where(good, 1.0 / torch.where(good, det, torch.ones_like(det)), torch.zeros_like(det))
    gu = (dzx * d - dzy * c) * inv
    gv = (dzy * a - dzx * b) * inv
    return gu, gv


def _bilinear_taps(uv):
    """4 neighbours of sub-pixel positions: integer (u, v) (..., 4) each and weights (..., 4)."""
    u0, v0 = torch.floor(uv[..., 0]), torch.floor(uv[..., 1])
    fu, fv = uv[..., 0] - u0, uv[..., 1] - v0
    tu = torch.stack([u0, u0 + 1, u0, u0 + 1], dim=-1)
    tv = torch.stack([v0, v0, v0 + 1, v0 + 1], dim=-1)
    w = torch.stack([(1 - fu) * (1 - fv), fu * (1 - fv), (1 - fu) * fv, fu * fv], dim=-1)
    return tu, tv, w


def warp(image: torch.Tensor, depth: torch.Tensor, K: torch.Tensor, dR: torch.Tensor, dT: torch.Tensor,
         valid: torch.Tensor | None = None, cfg: AugmentConfig | None = None) -> dict[str, torch.Tensor]:
    """Forward-warp images and depth maps to the cameras moved by ``(dR, dT)``.

    Args:
        image: (B, C, H, W) float; any channels (RGB, plus e.g. a depth confidence to carry along).
        depth: (B, H, W) z-depth of the source view (any unit); 0 or non-finite = no depth.
        K: (B, 3, 3) intrinsics (OpenCV pixel centres), shared by source and target view.
        dR: (B, 3, 3), dT: (B, 3) camera motion: ``p_new = dR p_cam + dT`` (same unit as depth).
        valid: optional (B, H, W) bool: source pixels to use (default: every pixel with depth).
        cfg: splatting options (``splat``, ``colour``, ``blend_tolerance``, ``min_weight``,
            ``fill_cracks``, ``crack_*``, ``hole_value``); default ``AugmentConfig()``.

    Returns:
        dict with ``image`` (B, C, H, W) the warped image (``hole_value`` at holes), ``depth``
        (B, H, W) the warped z-depth in the new camera (0 at holes), ``hole`` (B, H, W) bool target
        pixels that received no sample and were not filled as cracks, ``crack`` (B, H, W) bool the
        filled cracks.
    """
    cfg = cfg or AugmentConfig()
    _check(image, depth, K, dR, dT, valid)
    B, C, H, W = image.shape
    HW = H * W
    dev = image.device
    gdt = torch.float64 if depth.dtype == torch.float64 else torch.float32
    K, dR, dT = K.to(gdt), dR.to(gdt), dT.to(gdt)

    d = depth.to(gdt)
    src_ok = torch.isfinite(d) & (d > 0)
    if valid is not None:
        src_ok &= valid.bool()
    d = torch.where(src_ok, d, torch.zeros((), dtype=gdt, device=dev))
    X = depth_to_points(d, K).reshape(B, HW, 3)
    Xn = transform_points(dR, dT, X)
    uv, z, inside = _to_pixels(K, Xn, src_ok.reshape(B, HW), H, W)
    inside &= z > _NEAR_RATIO * d.reshape(B, HW)

    # --- candidates: (B, HW, k) target pixel, weight --------------------------------------------
    if cfg.splat == "nearest":
        tu, tv = torch.round(uv[..., 0:1]), torch.round(uv[..., 1:2])  # half to even: deterministic
        w = torch.ones_like(tu)
    else:
        tu, tv, w = _bilinear_taps(uv)
    k = tu.shape[-1]
    keep = (inside[..., None] & (tu >= 0) & (tu < W) & (tv >= 0) & (tv < H) & (w > 0)
            & (w >= cfg.min_weight))
    # Each sample's depth is carried to the target pixel centre along the surface (first order):
    # on a slanted surface the raw depths of samples up to a pixel away differ by the slope, which
    # would bias a nearest-depth z-buffer towards the near side.
    gu, gv = _target_depth_gradient(uv.reshape(B, H, W, 2), z.reshape(B, H, W), inside.reshape(B, H, W))
    zt = (z[..., None] + gu.reshape(B, HW, 1) * (tu - uv[..., 0:1])
          + gv.reshape(B, HW, 1) * (tv - uv[..., 1:2]))
    keep &= zt > 0
    # No compaction (boolean indexing was the main cost): dropped candidates go to a spare slot
    # at index B * HW with depth inf and weight 0.
    N = B * HW
    boff = (torch.arange(B, device=dev) * HW)[:, None, None]
    tgt = boff + tv.long().clamp(0, H - 1) * W + tu.long().clamp(0, W - 1)
    tgt = torch.where(keep, tgt, torch.full_like(tgt, N)).reshape(-1)  # flat target index
    src = (boff + torch.arange(HW, device=dev)[None, :, None]).expand(B, HW, k).reshape(-1)  # flat source
    keep = keep.reshape(-1)
    zc = torch.where(keep, zt.reshape(-1), torch.full((), torch.inf, dtype=gdt, device=dev))
    wc = torch.where(keep, w.reshape(-1), torch.zeros((), dtype=gdt, device=dev))

    # --- z-buffer ------------------------------------------------------------------------------
    zmin = torch.full((N + 1,), torch.inf, dtype=gdt, device=dev)
    zmin.scatter_reduce_(0, tgt, zc, reduce="amin", include_self=True)
    img_flat = image.permute(0, 2, 3, 1).reshape(N, C)
    splat_colour = cfg.colour == "splat"
    out_c = None
    if cfg.blend_tolerance > 0:
        front = keep & (zc <= zmin.take(tgt) * (1.0 + cfg.blend_tolerance))
        wf = torch.where(front, wc, torch.zeros_like(wc))
        zf = torch.where(front, zc, torch.zeros_like(zc))
        wsum = torch.zeros(N + 1, dtype=gdt, device=dev).index_add_(0, tgt, wf)[:N]
        hole = wsum <= 0
        den = torch.where(hole, torch.ones_like(wsum), wsum)
        out_z = torch.zeros(N + 1, dtype=gdt, device=dev).index_add_(0, tgt, wf * zf)[:N] / den
        if splat_colour:
            out_c = torch.zeros(N + 1, C, dtype=gdt, device=dev).index_add_(
                0, tgt, wf[:, None] * img_flat.to(gdt).repeat_interleave(k, dim=0))[:N] / den[:, None]
    else:
        # winner takes all: the nearest depth, then the smallest source index (deterministic ties)
        at_min = keep & (zc == zmin.take(tgt))
        win = torch.full((N + 1,), N, dtype=torch.long, device=dev)
        win.scatter_reduce_(0, torch.where(at_min, tgt, torch.full_like(tgt, N)), src, reduce="amin",
                            include_self=True)
        win = win[:N]
        hole = win == N
        out_z = zmin[:N]
        if splat_colour:
            out_c = img_flat[win.clamp_max(N - 1)].to(gdt)
    out_z = torch.where(hole, torch.zeros_like(out_z), out_z).reshape(B, H, W)
    hole = hole.reshape(B, H, W)

    # --- 1-pixel cracks ------------------------------------------------------------------------
    crack = torch.zeros_like(hole)
    if cfg.fill_cracks:
        crack, z_fill, nb = _crack_fill(out_z, hole, cfg)
        out_z = torch.where(crack, z_fill, out_z)
        if splat_colour:
            c_img = out_c.reshape(B, H, W, C).permute(0, 3, 1, 2)
            c_fill = _neighbour_mean(c_img, nb)
            out_c = torch.where(crack[:, None], c_fill, c_img).permute(0, 2, 3, 1).reshape(B * HW, C)
        hole = hole & ~crack

    # --- colour --------------------------------------------------------------------------------
    if not splat_colour:
        out_c, found = _backward_colour(img_flat, d, src_ok, out_z, hole, K, dR, dT, cfg)
        hole = hole | ~found
        out_z = torch.where(hole, torch.zeros_like(out_z), out_z)
        crack = crack & ~hole
    out_c = torch.where(hole.reshape(B * HW, 1), torch.full_like(out_c, cfg.hole_value), out_c)
    return {
        "image": out_c.reshape(B, H, W, C).permute(0, 3, 1, 2).to(image.dtype).contiguous(),
        "depth": out_z.to(depth.dtype if depth.is_floating_point() else gdt),
        "hole": hole,
        "crack": crack,
    }


def _backward_colour(img_flat, d, src_ok, z_t, hole, K, dR, dT, cfg):
    """Sample the source image at the source position of every non-hole target pixel.

    Bilinear over the 4 source pixels around the position, keeping only those whose depth agrees
    (relative ``cfg.colour_tolerance``) with the point's source depth. If none agrees (measured
    0.01-0.1% of the pixels with GT depth, 0.1-1% with noisy sensor depth: depth edges) the pixel
    becomes a hole rather than take another surface's colour. Returns colours (B*HW, C) and found
    (B, H, W).
    """
    B, H, W = z_t.shape
    HW = H * W
    dev = z_t.device
    Xt = depth_to_points(z_t, K).reshape(B, HW, 3)
    Xs = (Xt - dT[:, None, :]) @ dR  # dR^T (x - dT) for row vectors: back into the source camera
    uv, zs, ok = _to_pixels(K, Xs, ~hole.reshape(B, HW), H, W)
    tu, tv, w = _bilinear_taps(uv)
    inb = ok[..., None] & (tu >= 0) & (tu < W) & (tv >= 0) & (tv < H) & (w > 0)
    idx = (torch.arange(B, device=dev) * HW)[:, None, None] + tv.long().clamp(0, H - 1) * W \
        + tu.long().clamp(0, W - 1)
    dn = d.reshape(-1)[idx]
    same_surface = (dn - zs[..., None]).abs() <= cfg.colour_tolerance * zs[..., None]
    agree = inb & src_ok.reshape(-1)[idx] & same_surface
    wu = torch.where(agree, w, torch.zeros_like(w))
    wsum = wu.sum(-1)
    found = wsum > 0
    cols = img_flat[idx.reshape(-1)].reshape(B, HW, 4, -1).to(w.dtype)
    out = (wu[..., None] * cols).sum(-2) / torch.where(found, wsum, torch.ones_like(wsum))[..., None]
    return out.reshape(B * HW, -1), found.reshape(B, H, W)


_SHIFTS = [(dy, dx) for dy in (0, 1, 2) for dx in (0, 1, 2) if (dy, dx) != (1, 1)]


def _crack_fill(z, hole, cfg):
    """Which hole pixels are 1-pixel cracks inside a surface, and their depth.

    A hole pixel is a crack if at least ``cfg.crack_min_neighbours`` of its 8 neighbours are
    non-hole and their depths agree: ``z_max - z_min <= cfg.crack_tolerance * z_min``. Its depth
    is the mean of those neighbours. Returns (crack (B, H, W) bool, depth (B, H, W), have (B, H, W)
    float non-hole indicator used by :func:`_neighbour_mean`).
    """
    H, W = z.shape[-2:]
    have = (~hole).to(z.dtype)
    zp = F.pad(z[:, None], (1, 1, 1, 1))[:, 0]
    hp = F.pad(have[:, None], (1, 1, 1, 1))[:, 0]
    cnt = torch.zeros_like(z)
    zsum = torch.zeros_like(z)
    zlo = torch.full_like(z, torch.inf)
    zhi = torch.full_like(z, -torch.inf)
    for dy, dx in _SHIFTS:  # 8 shifted whole maps (padded slicing), not a loop over pixels
        zn, hn = zp[:, dy:dy + H, dx:dx + W], hp[:, dy:dy + H, dx:dx + W]
        m = hn > 0
        cnt += hn
        zsum += zn * hn
        zlo = torch.where(m, torch.minimum(zlo, zn), zlo)
        zhi = torch.where(m, torch.maximum(zhi, zn), zhi)
    crack = hole & (cnt >= cfg.crack_min_neighbours) & (zhi - zlo <= cfg.crack_tolerance * zlo)
    return crack, zsum / cnt.clamp_min(1), have


def _neighbour_mean(img, have):
    """(B, C, H, W) mean of the non-hole 8-neighbours (``have`` (B, H, W) 0/1)."""
    H, W = img.shape[-2:]
    ip = F.pad(img, (1, 1, 1, 1))
    hp = F.pad(have[:, None], (1, 1, 1, 1))
    csum = torch.zeros_like(img)
    cnt = torch.zeros_like(img[:, :1])
    for dy, dx in _SHIFTS:
        hn = hp[:, :, dy:dy + H, dx:dx + W]
        csum += ip[:, :, dy:dy + H, dx:dx + W] * hn
        cnt += hn
    return csum / cnt.clamp_min(1)
