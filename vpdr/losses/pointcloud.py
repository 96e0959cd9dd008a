"""Point-cloud completion losses (paper sec. 3.4): l_pcl, the occupancy masses delta and l_delta,
the Chamfer alternative (``pcl_loss: chamfer`` ablation) and the completed cloud C_tau.

Nearest neighbours. Only the *index* of each GT point's nearest support point is needed (the
distance is then recomputed differentiably from the gathered pair), so the search runs without
autograd with ``torch.cdist`` over chunks of GT points: memory stays at chunk x M distances (the
chunk is sized to ~16M entries, 64 MB in float32) instead of N x M, and it runs on whatever device
the tensors are on. At training sizes (N, M <= 10^4) that is <= 10^8 distances per cloud, ~0.1-0.3 s
on 2 CPU cores and negligible on a GPU. pytorch3d's ``knn_points`` would do the same but is not
installed; a KD-tree (scipy cKDTree) would be faster on the CPU for large M but forces a device
transfer.
"""

from __future__ import annotations

import torch

from vpdr.geometry import invert_pose, transform_points

_CHUNK_ENTRIES = 1 << 24


def _check_cloud(name: str, x: torch.Tensor) -> None:
    if x.ndim != 3 or x.shape[-1] != 3:
        raise ValueError(f"{name}: expected a (B, N, 3) point cloud, got {tuple(x.shape)}")


def nearest_index(query: torch.Tensor, ref: torch.Tensor, chunk: int | None = None) -> torch.Tensor:
    """Index of each query point's nearest reference point (no gradient; ties -> lowest index).

    Args:
        query: (B, N, 3); ref: (B, M, 3).
        chunk: query points per cdist call (default: ~16M distances per call).

    Returns:
        (B, N) int64 indices into ref.
    """
    _check_cloud("nearest_index(query)", query)
    _check_cloud("nearest_index(ref)", ref)
    if query.shape[0] != ref.shape[0]:
        raise ValueError(f"nearest_index: batch sizes differ ({query.shape[0]} vs {ref.shape[0]})")
    chunk = chunk or max(1, _CHUNK_ENTRIES // max(ref.shape[1], 1))
    with torch.no_grad():
        return torch.cat([torch.cdist(q, ref).argmin(dim=-1) for q in query.split(chunk, dim=1)], dim=1)


def _gather(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    return torch.gather(x, 1, idx[..., None].expand(*idx.shape, x.shape[-1]))


def _masked_mean(v: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    if mask is None:
        return v.mean(dim=1)
    v = torch.where(mask, v, torch.zeros_like(v))  # padded entries may hold anything, NaN included
    return v.sum(dim=1) / mask.sum(dim=1).clamp_min(1).to(v.dtype)


def support_fit_loss(S: torch.Tensor, C: torch.Tensor, C_mask: torch.Tensor | None = None,
                     chunk: int | None = None) -> dict[str, torch.Tensor]:
    """``l_pcl(S) = 1/|C| sum_c min_m ||c - s_m||`` and the occupancy targets ``delta``.

    Args:
        S: (B, M, 3) predicted support points; C: (B, N, 3) ground-truth clouds (same frame/units).
        C_mask: optional (B, N) bool, True = real point (clouds padded to a common N).
        chunk: see :func:`nearest_index`.

    Returns:
        dict: ``l_pcl`` (B,), ``delta`` (B, M) fraction of the GT points whose nearest support point
        is s_m (sums to 1 over m; no gradient), ``nn_index`` (B, N).
    """
    _check_cloud("support_fit_loss(S)", S)
    _check_cloud("support_fit_loss(C)", C)
    if C_mask is not None and C_mask.shape != C.shape[:2]:
        raise ValueError(f"support_fit_loss: expected C_mask {tuple(C.shape[:2])}, got {tuple(C_mask.shape)}")
    C = C.to(S.dtype)
    if C_mask is not None:
        C = torch.where(C_mask[..., None], C, torch.zeros_like(C))
    idx = nearest_index(C, S, chunk)
    dist = torch.linalg.vector_norm(C - _gather(S, idx), dim=-1)  # (B, N), differentiable in S
    w = torch.ones_like(dist) if C_mask is None else C_mask.to(dist.dtype)
    counts = torch.zeros(S.shape[:2], dtype=dist.dtype, device=S.device).scatter_add_(1, idx, w)
    delta = counts / w.sum(dim=1, keepdim=True).clamp_min(1.0)
    return {"l_pcl": _masked_mean(dist, C_mask), "delta": delta.detach(), "nn_index": idx}


def delta_loss(delta_hat: torch.Tensor, delta: torch.Tensor) -> torch.Tensor:
    """``l_delta = sum_m (delta_hat_m - delta_m)^2``; (B, M), (B, M) -> (B,).

    With M support points both vectors are ~1/M per entry, so l_delta is of order 1/M: scale its
    weight with M (e.g. weight M) to keep it comparable to l_pcl.
    """
    if delta_hat.shape != delta.shape or delta.ndim != 2:
        raise ValueError(f"delta_loss: expected two (B, M) tensors, got {tuple(delta_hat.shape)} "
                         f"and {tuple(delta.shape)}")
    return ((delta_hat - delta) ** 2).sum(dim=-1)


def chamfer_distance(S: torch.Tensor, C: torch.Tensor, C_mask: torch.Tensor | None = None,
                     chunk: int | None = None) -> dict[str, torch.Tensor]:
    """Symmetric (unsquared) Chamfer distance between support points and GT clouds.

    ``chamfer = mean_c min_s ||c - s|| + mean_s min_c ||s - c||``; the first term is l_pcl.

    Args:
        S: (B, M, 3); C: (B, N, 3); C_mask: optional (B, N) bool (True = real point).

    Returns:
        dict: ``chamfer`` (B,), ``gt_to_pred`` (B,), ``pred_to_gt`` (B,).
    """
    fit = support_fit_loss(S, C, C_mask, chunk)
    C = C.to(S.dtype)
    if C_mask is not None:
        # Padded points become copies of the cloud's first real point: a duplicate never changes
        # a nearest-neighbour distance.
        if not bool(C_mask.any(dim=1).all()):
            raise ValueError("chamfer_distance: a GT cloud has no valid point")
        first = _gather(C, C_mask.to(torch.int8).argmax(dim=1, keepdim=True))  # (B, 1, 3)
        C = torch.where(C_mask[..., None], C, first)
    idx = nearest_index(S, C, chunk)
    pred_to_gt = torch.linalg.vector_norm(S - _gather(C, idx), dim=-1).mean(dim=1)
    return {"chamfer": fit["l_pcl"] + pred_to_gt, "gt_to_pred": fit["l_pcl"], "pred_to_gt": pred_to_gt}


def pointcloud_loss(pred: dict, C: torch.Tensor, C_mask: torch.Tensor | None = None,
                    loss: str = "nn", chunk: int | None = None) -> dict[str, torch.Tensor]:
    """Stage-2 losses on Phi_pcl's outputs.

    Args:
        pred: ``S`` (B, M, 3) and ``delta`` (B, M) from :meth:`vpdr.models.VpDRNet.complete_pointcloud`.
        C: (B, N, 3) GT clouds in the global frame and network units (:func:`sequence_to_global`).
        C_mask: optional (B, N) bool, True = real point.
        loss: ``"nn"`` (the paper's l_pcl) or ``"chamfer"`` (ablation: symmetric Chamfer).

    Returns:
        dict: ``loss_pcl``, ``loss_delta`` scalars (batch means); ``l_pcl`` (B,), ``l_delta`` (B,),
        ``delta_target`` (B, M), and for chamfer ``chamfer`` (B,).
    """
    if loss not in ("nn", "chamfer"):
        raise ValueError(f"pointcloud_loss: loss must be 'nn' or 'chamfer', got {loss!r}")
    fit = support_fit_loss(pred["S"], C, C_mask, chunk)
    out = {"l_pcl": fit["l_pcl"], "delta_target": fit["delta"]}
    out["l_delta"] = delta_loss(pred["delta"], fit["delta"])
    if loss == "chamfer":
        out["chamfer"] = chamfer_distance(pred["S"], C, C_mask, chunk)["chamfer"]
        out["loss_pcl"] = out["chamfer"].mean()
    else:
        out["loss_pcl"] = out["l_pcl"].mean()
    out["loss_delta"] = out["l_delta"].mean()
    return out


def completed_cloud(S: torch.Tensor, delta_hat: torch.Tensor, tau: float) -> list[torch.Tensor]:
    """``C_tau = {s_m : delta_hat_m >= tau}`` per batch element.

    Args:
        S: (B, M, 3) or (M, 3); delta_hat: (B, M) or (M,) masses (softmax: uniform = 1 / M);
        tau: threshold in mass units.

    Returns:
        list of B tensors (k_b, 3) (one tensor for unbatched input, in a list of length 1).
    """
    if S.ndim == 2:
        S, delta_hat = S[None], delta_hat[None]
    if S.ndim != 3 or S.shape[-1] != 3 or delta_hat.shape != S.shape[:2]:
        raise ValueError(f"completed_cloud: expected S (B, M, 3) and delta (B, M), got {tuple(S.shape)} "
                         f"and {tuple(delta_hat.shape)}")
    return [s[d >= tau] for s, d in zip(S, delta_hat, strict=True)]


def sequence_to_global(points: torch.Tensor, R: torch.Tensor, T: torch.Tensor, R_hat: torch.Tensor,
                       T_hat: torch.Tensor, scale) -> torch.Tensor:
    """Move a sequence's GT cloud into the network's global frame through one frame's two poses.

    ``x -> R_hat^T (lambda (R x + T) - T_hat)``: into the frame's camera with the sequence pose, to
    network units with lambda, out to the global frame with the predicted pose (the frame in which
    Phi_pcl sees the points back-projected from the predicted depth).

    Args:
        points: (B, N, 3) sequence world coordinates, sequence units.
        R: (B, 3, 3), T: (B, 3) the frame's sequence pose; R_hat, T_hat: its predicted pose.
        scale: float or (B,) lambda (network units per sequence unit; 1 for metric sequences).

    Returns:
        (B, N, 3) global-frame points, network units.
    """
    _check_cloud("sequence_to_global(points)", points)
    lam = torch.as_tensor(scale, dtype=points.dtype, device=points.device).reshape(-1, 1, 1)
    cam = lam * transform_points(R, T, points)
    R_inv, T_inv = invert_pose(R_hat, T_hat)
    return transform_points(R_inv, T_inv, cam)
