"""Depth losses (paper sec. 3.3) and the per-sequence scale lambda (sec. 3.2, supp. A.1).

Units. The network predicts depth d_hat and translations T_hat in its own units ("network units",
the global frame). A sequence's depth d and poses are in its own units: metres for KinectFusion,
arbitrary per-sequence SfM units for COLMAP. The per-sequence scale

    lambda = network units per sequence unit:   T_hat_t't ~ lambda T_t't,   d_hat ~ lambda d,

is the main paper's (``T_hat_t't = lambda^i T_t't`` and ``|d_j - lambda^-1 d_hat_j|`` in L_D); it is
1 for metric sequences. Supp. A.1 prints the ratio the other way up; we use the orientation that
makes the two formulas of the main paper consistent (see :func:`vpdr.losses.pair_scale`).

L_D. The paper's Laplace NLL is ``ln(sqrt(2) sigma_j) + sqrt(2) |d_j - d_hat_j / lambda| / sigma_j``.
We take the predicted sigma_hat in network units like d_hat (the network cannot know a sequence's
arbitrary SfM scale, so it cannot predict a sigma in that scale): sigma_seq = sigma_hat / lambda.
Substituting and dropping the constant -ln(lambda), the loss is, in network units,

    L_D,j = ln(sqrt(2) sigma_hat_j) + sqrt(2) |lambda d_j - d_hat_j| / sigma_hat_j,

identical to the paper's for lambda = 1 (KinectFusion). It is averaged over valid pixels (the paper
sums; the mean does not change with the image size). Minimized at d_hat = lambda d and, for a
given residual r, at sigma_hat = sqrt(2) |r|.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

_SQRT2 = math.sqrt(2.0)


def _valid_mask(name, depth_hat, depth_gt, conf, mask):
    if depth_hat.ndim != 3 or depth_gt.shape != depth_hat.shape or conf.shape != depth_hat.shape:
        raise ValueError(f"{name}: expected depth_hat, depth_gt, conf of one shape (B, H, W), got "
                         f"{tuple(depth_hat.shape)}, {tuple(depth_gt.shape)}, {tuple(conf.shape)}")
    valid = (conf > 0) & torch.isfinite(depth_gt) & (depth_gt > 0)
    if mask is not None:
        if mask.shape != depth_hat.shape:
            raise ValueError(f"{name}: expected mask {tuple(depth_hat.shape)}, got {tuple(mask.shape)}")
        valid = valid & mask.bool()
    # Zero the invalid targets: a NaN there would reach the gradient through |.|'s sign (0 * NaN).
    return valid, torch.where(valid, depth_gt, torch.zeros_like(depth_gt))


def _scale(scale, B, like):
    s = torch.as_tensor(scale, dtype=like.dtype, device=like.device)
    if s.ndim == 0:
        s = s.expand(B)
    if s.shape != (B,):
        raise ValueError(f"scale: expected a float or a (B={B},) tensor, got shape {tuple(s.shape)}")
    return s[:, None, None]


def _reduce(per_pixel, valid, weights):
    w = valid.to(per_pixel.dtype) * (1.0 if weights is None else weights)
    per_pixel = torch.where(valid, per_pixel, torch.zeros_like(per_pixel))  # no NaN from invalid pixels
    num = (per_pixel * w).sum(dim=(1, 2))
    den = w.sum(dim=(1, 2))
    return num.sum() / den.sum().clamp_min(1e-12), num / den.clamp_min(1e-12), valid.sum(dim=(1, 2))


def depth_nll(depth_hat: torch.Tensor, sigma_hat: torch.Tensor, depth_gt: torch.Tensor, conf: torch.Tensor,
              scale=1.0, mask: torch.Tensor | None = None, weight_by_conf: bool = False) -> dict:
    """Laplace depth NLL L_D (module docstring) averaged over valid pixels.

    Args:
        depth_hat: (B, H, W) predicted z-depth, network units.
        sigma_hat: (B, H, W) predicted Laplace standard deviation (> 0), network units.
        depth_gt: (B, H, W) the sequence's z-depth (metres or SfM units); 0 / non-finite = invalid.
        conf: (B, H, W) the store's ``D_conf`` in [0, 1]; 0 = invalid pixel (ignored).
        scale: lambda, float or (B,): network units per sequence unit (1 for metric sequences; from
            :class:`ScaleTracker` for SfM).
        mask: optional (B, H, W) bool, False = ignore (e.g. holes of a DIBR-augmented view).
        weight_by_conf: weight each pixel by ``conf`` instead of counting valid pixels equally.

    Returns:
        dict: ``loss_D`` scalar (mean over the batch's valid pixels), ``nll`` (B,) per-image mean,
        ``n_valid`` (B,) valid pixel counts, ``abs_rel`` (B,) mean |lambda d - d_hat| / (lambda d)
        (no gradient, for logging).
    """
    valid, depth_gt = _valid_mask("depth_nll", depth_hat, depth_gt, conf, mask)
    if sigma_hat.shape != depth_hat.shape:
        raise ValueError(f"depth_nll: expected sigma_hat {tuple(depth_hat.shape)}, "
                         f"got {tuple(sigma_hat.shape)}")
    target = _scale(scale, depth_hat.shape[0], depth_hat) * depth_gt
    r = (target - depth_hat).abs()
    per_pixel = torch.log(_SQRT2 * sigma_hat) + _SQRT2 * r / sigma_hat
    loss, per_image, n = _reduce(per_pixel, valid, conf if weight_by_conf else None)
    with torch.no_grad():
        _, abs_rel, _ = _reduce(r / target.clamp_min(1e-12), valid, None)
    return {"loss_D": loss, "nll": per_image, "n_valid": n, "abs_rel": abs_rel}


def berhu_loss(depth_hat: torch.Tensor, depth_gt: torch.Tensor, conf: torch.Tensor, scale=1.0,
               mask: torch.Tensor | None = None, c_fraction: float = 0.2) -> dict:
    """Reverse Huber loss of Laina et al. (2016), for the BerHu-Net baseline (supp. B.1).

    ``B(r) = |r|`` if ``|r| <= c`` else ``(r^2 + c^2) / (2c)``, with the adaptive cut-off
    ``c = c_fraction * max |r|`` over the batch's valid pixels (no gradient through c), r in network
    units (``lambda d - d_hat``). Shapes as :func:`depth_nll`.

    Returns:
        dict: ``loss_D`` scalar (mean over valid pixels), ``per_image`` (B,), ``c`` the cut-off.
    """
    valid, depth_gt = _valid_mask("berhu_loss", depth_hat, depth_gt, conf, mask)
    r = (_scale(scale, depth_hat.shape[0], depth_hat) * depth_gt - depth_hat).abs()
    r = torch.where(valid, r, torch.zeros_like(r))
    c = (c_fraction * r.detach().max()).clamp_min(1e-12)
    per_pixel = torch.where(r <= c, r, (r**2 + c**2) / (2 * c))
    loss, per_image, _ = _reduce(per_pixel, valid, None)
    return {"loss_D": loss, "per_image": per_image, "c": c}


class ScaleTracker:
    """Moving average, per sequence, of the scale lambda (network units per sequence unit).

    Each Siamese pair gives a sample lambda_tt' (:func:`vpdr.losses.pair_scale`, returned as
    ``viewpoint_loss(...)["lambda"]``) essentially for free. Scales are ratios, so we average
    log(lambda) (a geometric mean: a sample 2x too large and one 2x too small cancel). The k-th
    update uses the weight ``min(momentum, k / (k + 1))``: a plain running mean over the first
    ~1 / (1 - momentum) samples, then an exponential moving average that follows the network's units
    as they drift during training. Metric sequences always have lambda = 1.

    State (``state_dict``) is plain Python (str -> [log_lambda, count]) so it saves in checkpoints
    loadable with ``torch.load(weights_only=True)``.
    """

    def __init__(self, momentum: float = 0.99, default: float = 1.0):
        if not 0.0 <= momentum < 1.0:
            raise ValueError(f"ScaleTracker: momentum must be in [0, 1), got {momentum}")
        if default <= 0:
            raise ValueError(f"ScaleTracker: default must be > 0, got {default}")
        self.momentum = momentum
        self.default = default
        self._log: dict[str, float] = {}
        self._count: dict[str, int] = {}

    def update(self, sequence_ids: Sequence, lam: torch.Tensor, metric=False) -> None:
        """Fold in one batch of samples.

        Args:
            sequence_ids: B sequence identifiers (str or int; stored as str).
            lam: (B,) lambda samples; non-finite or <= 0 ones are skipped (degenerate baselines).
            metric: bool or (B,) bool; metric sequences are not tracked (lambda = 1).
        """
        lam = torch.as_tensor(lam).detach().double().cpu().reshape(-1)
        if len(sequence_ids) != lam.numel():
            raise ValueError(f"ScaleTracker.update: {len(sequence_ids)} ids for {lam.numel()} samples")
        m = torch.as_tensor(metric, dtype=torch.bool).cpu().reshape(-1).expand(lam.numel())
        for sid, x, is_metric in zip(sequence_ids, lam.tolist(), m.tolist(), strict=True):
            if is_metric or not math.isfinite(x) or x <= 0:
                continue
            sid = str(sid)
            k = self._count.get(sid, 0)
            if k == 0:
                self._log[sid] = math.log(x)
            else:
                w = min(self.momentum, k / (k + 1))
                self._log[sid] = w * self._log[sid] + (1 - w) * math.log(x)
            self._count[sid] = k + 1

    def get(self, sequence_ids: Sequence, metric=False, device=None, dtype=torch.float32) -> torch.Tensor:
        """(B,) current lambda per id: 1 for metric sequences, ``default`` for ids never updated."""
        m = torch.as_tensor(metric, dtype=torch.bool).reshape(-1).expand(len(sequence_ids)).tolist()
        vals = [1.0 if is_m else math.exp(self._log[str(s)]) if str(s) in self._log else self.default
                for s, is_m in zip(sequence_ids, m, strict=True)]
        return torch.tensor(vals, dtype=dtype, device=device)

    def count(self, sequence_id) -> int:
        """Number of samples folded in for one sequence."""
        return self._count.get(str(sequence_id), 0)

    def state_dict(self) -> dict:
        return {"momentum": self.momentum, "default": self.default,
                "scales": {k: [self._log[k], self._count[k]] for k in self._log}}

    def load_state_dict(self, state: dict) -> None:
        self.momentum = float(state["momentum"])
        self.default = float(state["default"])
        self._log = {k: float(v[0]) for k, v in state["scales"].items()}
        self._count = {k: int(v[1]) for k, v in state["scales"].items()}
