"""Augment a training batch: replace random samples by views rendered from a perturbed camera."""

from __future__ import annotations

import torch

from vpdr.augment.config import AugmentConfig
from vpdr.augment.perturb import sample_perturbation, scene_centre_depth
from vpdr.augment.warp import warp
from vpdr.geometry import compose_poses


def augment_batch(batch: dict[str, torch.Tensor], cfg: AugmentConfig,
                  generator: torch.Generator | None = None,
                  depth: torch.Tensor | None = None, valid: torch.Tensor | None = None,
                  carry: tuple[str, ...] = ("conf",)) -> dict[str, torch.Tensor]:
    """Replace each sample, with probability ``cfg.probability``, by a new view (paper sec. 4).

    For an augmented sample ``(f, g, D)``: draw ``(dR, dT)`` (:func:`sample_perturbation`, scaled by
    the scene-centre depth of the warping depth), forward-warp the image (and the ``carry`` maps)
    with the warping depth (:func:`warp`), and set the new pose ``g* = (dR, dT) o g``:
    ``R* = dR R``, ``T* = dR T + dT``. The intrinsics do not change. Other samples are returned
    unchanged, with no holes.

    Any leading dimensions are allowed (e.g. the ``(B, 2)`` pairs of
    :class:`vpdr.data.pairs.PairBatches`); below, ``...`` stands for them.

    Args:
        batch: ``image`` (..., C, H, W) float (RGB in [0, 1]), ``K`` (..., 3, 3), ``R`` (..., 3, 3),
            ``T`` (..., 3) world-to-camera, and ``depth`` (..., H, W) unless ``depth`` is given;
            optional per-pixel float maps named in ``carry`` (e.g. ``conf`` (..., H, W)).
        cfg: the augmentation options (``enabled`` False returns the batch with no holes).
        generator: CPU ``torch.Generator`` for reproducible draws (choice of samples and motions).
        depth: (..., H, W) the depth to warp with, in the unit of ``T`` (e.g. the network's own
            Phi_depth prediction, detached); default ``batch["depth"]`` (sensor / SfM depth).
        valid: optional (..., H, W) bool: pixels of ``depth`` to trust (default: depth > 0).
        carry: names of per-pixel (..., H, W) float maps of ``batch`` warped like the image.

    Returns:
        a new dict: every key of ``batch``, with ``image``, ``depth`` (augmented samples: the warped
        warping depth D*, 0 at holes; others: ``batch["depth"]`` unchanged), ``R``, ``T``, the carried
        maps replaced, plus ``hole`` (..., H, W) bool (losses must ignore these pixels),
        ``augmented`` (...) bool, ``dR`` (..., 3, 3) and ``dT`` (..., 3) (identity where not
        augmented).
    """
    for key in ("image", "K", "R", "T"):
        if key not in batch:
            raise ValueError(f"batch: missing key {key!r} (have {sorted(batch)})")
    image = batch["image"]
    if image.ndim < 4:
        raise ValueError(f"batch['image']: expected (..., C, H, W), got {tuple(image.shape)}")
    lead, (C, H, W) = tuple(image.shape[:-3]), tuple(image.shape[-3:])
    D = batch.get("depth") if depth is None else depth
    if D is None:
        raise ValueError("augment_batch: no depth to warp with (pass depth= or a batch with 'depth')")
    for name, x, tail in (("depth", D, (H, W)), ("K", batch["K"], (3, 3)), ("R", batch["R"], (3, 3)),
                          ("T", batch["T"], (3,))):
        if tuple(x.shape) != lead + tail:
            raise ValueError(f"{name}: expected {lead + tail}, got {tuple(x.shape)}")
    if valid is not None and tuple(valid.shape) != lead + (H, W):
        raise ValueError(f"valid: expected {lead + (H, W)}, got {tuple(valid.shape)}")
    for key in carry:
        if key in batch and tuple(batch[key].shape) != lead + (H, W):
            raise ValueError(f"batch[{key!r}]: expected {lead + (H, W)}, got {tuple(batch[key].shape)}")
    carried = [k for k in carry if k in batch]

    B = 1
    for n in lead:
        B *= n
    dev = image.device
    out = dict(batch)
    if "depth" not in out:
        out["depth"] = D
    eye = torch.eye(3, dtype=batch["R"].dtype, device=dev).expand(*lead, 3, 3)
    zero = torch.zeros(*lead, 3, dtype=batch["T"].dtype, device=dev)
    if not cfg.enabled or cfg.probability <= 0.0 or B == 0:
        out.update(hole=torch.zeros(*lead, H, W, dtype=torch.bool, device=dev),
                   augmented=torch.zeros(lead, dtype=torch.bool, device=dev), dR=eye.clone(), dT=zero)
        return out

    flat = {k: v.reshape(B, *v.shape[len(lead):]) for k, v in
            (("image", image), ("depth", D), ("K", batch["K"]), ("R", batch["R"]), ("T", batch["T"]))}
    vf = valid.reshape(B, H, W) if valid is not None else None
    Dw = flat["depth"].detach()
    apply = torch.rand(B, generator=generator) < cfg.probability
    dc = scene_centre_depth(Dw, vf, cfg.centre_window)
    dR, dT = sample_perturbation(B, dc, cfg, generator)
    dR = dR.to(dev, batch["R"].dtype)
    dT = dT.to(dev, batch["T"].dtype)
    apply = apply.to(dev)
    dR = torch.where(apply[:, None, None], dR, torch.eye(3, dtype=dR.dtype, device=dev))
    dT = torch.where(apply[:, None], dT, torch.zeros_like(dT))

    src = flat["image"].detach()
    if carried:
        src = torch.cat([src] + [batch[k].reshape(B, 1, H, W).to(src.dtype) for k in carried], dim=1)
    idx = torch.nonzero(apply).squeeze(1)  # warp only the chosen samples
    if idx.numel() == 0:
        # nothing drawn: the batch unchanged (the warp cannot reshape an empty batch)
        out.update(hole=torch.zeros(*lead, H, W, dtype=torch.bool, device=dev),
                   augmented=apply.reshape(lead), dR=eye.clone(), dT=zero)
        return out
    w = warp(src[idx], Dw[idx], flat["K"][idx], dR[idx], dT[idx], None if vf is None else vf[idx], cfg)

    new_img = flat["image"].clone()
    new_img[idx] = w["image"][:, :C].to(new_img.dtype)
    # samples left alone keep the batch's own depth (the label), not the warping depth
    base = batch["depth"] if "depth" in batch else D
    new_depth = base.detach().reshape(B, H, W).clone()
    new_depth[idx] = w["depth"].to(new_depth.dtype)
    hole = torch.zeros(B, H, W, dtype=torch.bool, device=dev)
    hole[idx] = w["hole"]
    R_new, T_new = compose_poses(dR, dT, flat["R"], flat["T"])
    out.update(
        image=new_img.reshape(image.shape),
        depth=new_depth.reshape(*lead, H, W),
        R=R_new.reshape(batch["R"].shape),
        T=T_new.reshape(batch["T"].shape),
        hole=hole.reshape(*lead, H, W),
        augmented=apply.reshape(lead),
        dR=dR.reshape(*lead, 3, 3),
        dT=dT.reshape(*lead, 3),
    )
    for j, k in enumerate(carried):
        m = batch[k].reshape(B, H, W).clone()
        m[idx] = w["image"][:, C + j].to(m.dtype)
        out[k] = m.reshape(*lead, H, W)
    return out


def align_depth_scale(depth: torch.Tensor, reference: torch.Tensor, valid: torch.Tensor | None = None,
                      ) -> torch.Tensor:
    """Rescale a depth map per sample to the unit of a reference (e.g. the network's Phi_depth
    prediction, in network units, to the sample's SfM / sensor depth, the unit of its pose ``T``).

    The scale is the median of ``reference / depth`` over pixels where both are valid (robust to
    the reference's noise and holes); samples without such pixels keep scale 1.

    Args:
        depth: (..., H, W) depth to rescale (> 0 where valid).
        reference: (..., H, W) depth in the target unit; 0 or non-finite = missing.
        valid: optional (..., H, W) bool: pixels to use.

    Returns:
        (..., H, W) ``depth`` times its per-sample scale.
    """
    if depth.shape != reference.shape:
        raise ValueError(f"depth, reference: expected equal shapes, got {tuple(depth.shape)}, "
                         f"{tuple(reference.shape)}")
    lead, (H, W) = depth.shape[:-2], depth.shape[-2:]
    d, r = depth.reshape(-1, H * W), reference.reshape(-1, H * W)
    ok = torch.isfinite(d) & torch.isfinite(r) & (d > 0) & (r > 0)
    if valid is not None:
        ok &= valid.reshape(-1, H * W).bool()
    ratio = torch.where(ok, r / torch.where(ok, d, torch.ones_like(d)), torch.full_like(d, torch.nan))
    scale = torch.nan_to_num(ratio.nanmedian(dim=1).values, nan=1.0)
    return (d * scale[:, None]).reshape(*lead, H, W)

