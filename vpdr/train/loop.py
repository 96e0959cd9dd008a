"""Shared pieces of both training stages: optimizer, plateau schedule, resume, loss log, the loop.

Reproducibility. Every random draw of a step comes from :func:`step_generator` (seed, step, stream)
or from the batch itself (:class:`vpdr.data.PairBatches` is a pure function of (seed, step)), and a
periodic checkpoint holds everything else that changes during training (weights and batch-norm
statistics, optimizer and scheduler state, the plateau window, the per-sequence scales). A run
killed after a checkpoint and resumed therefore performs the same floating-point operations as an
uninterrupted one and ends with bitwise identical weights (tests/train/test_resume.py), provided it
runs with the same number of threads on the same machine.
"""

from __future__ import annotations

import csv
import hashlib
import json
import logging
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from vpdr.config import to_dict
from vpdr.log import progress
from vpdr.train.checkpoint import load_checkpoint, save_checkpoint

log = logging.getLogger(__name__)


def make_optimizer(params, cfg):
    """SGD with momentum (the paper) or Adam (``cfg.optimizer``, ``lr``, ``momentum``, ``weight_decay``).

    ``params``: tensors, or parameter groups (dicts) whose ``lr_scale`` multiplies ``cfg.lr``
    (see :func:`trunk_param_groups`).
    """
    groups = [dict(g) for g in params] if params and isinstance(params[0], dict) else [{"params": list(params)}]
    for g in groups:
        g["lr"] = cfg.lr * g.pop("lr_scale", 1.0)
    if cfg.optimizer == "adam":
        return torch.optim.Adam(groups, lr=cfg.lr, weight_decay=cfg.weight_decay)
    return torch.optim.SGD(groups, lr=cfg.lr, momentum=cfg.momentum, weight_decay=cfg.weight_decay)


def trunk_param_groups(model: torch.nn.Module, exclude: tuple[str, ...] = (), trunk_lr_scale: float = 1.0):
    """The trained parameters of ``model`` as optimizer groups: ``trunk.*`` at ``trunk_lr_scale``
    times the learning rate, the rest at the learning rate.

    A pretrained trunk fine-tuned at the heads' rate can lose what ImageNet gave it to fit the
    training scenes (the learning bench measures it); ``trunk_lr_scale: 0`` freezes it (its
    parameters stop requiring gradients, which also skips the trunk's backward pass).

    Args:
        exclude: name prefixes left out (e.g. ``("pcl.",)``: stage 2's branch).

    Returns:
        a list of ``{"params": [...], "lr_scale": float}`` for :func:`make_optimizer`.
    """
    trunk, rest = [], []
    for name, p in model.named_parameters():
        if name.startswith(exclude):
            continue
        (trunk if name.startswith("trunk.") else rest).append(p)
    if trunk_lr_scale == 0:
        for p in trunk:
            p.requires_grad_(False)
        trunk = []
    return [g for g in ({"params": trunk, "lr_scale": trunk_lr_scale}, {"params": rest, "lr_scale": 1.0})
            if g["params"]]


def group_params(params) -> list:
    """The tensors of ``params`` (tensors or parameter groups), e.g. for gradient clipping."""
    if params and isinstance(params[0], dict):
        return [p for g in params for p in g["params"]]
    return list(params)


def train_mode(model: torch.nn.Module, freeze_trunk_bn: bool = False) -> None:
    """``model.train()``, with the trunk's batch-norm layers in eval mode when ``freeze_trunk_bn``.

    Small batches of object crops give noisy batch statistics; a pretrained trunk then keeps the
    ImageNet running mean and variance it was trained with.
    """
    model.train()
    if freeze_trunk_bn and hasattr(model, "trunk"):
        for m in model.trunk.modules():
            if isinstance(m, (torch.nn.BatchNorm1d, torch.nn.BatchNorm2d)):
                m.eval()


def make_scheduler(opt, cfg):
    """Learning rate lowered tenfold when the windowed training loss stops improving (the paper)."""
    return torch.optim.lr_scheduler.ReduceLROnPlateau(opt, mode="min", factor=0.1,
                                                      patience=cfg.plateau_patience, min_lr=cfg.min_lr)


def run_signature(**parts) -> str:
    """Hash of everything that defines a run: a checkpoint of another run is never resumed."""
    def conv(x):
        if hasattr(x, "__dataclass_fields__"):
            return to_dict(x)
        if isinstance(x, (list, tuple)):
            return [conv(v) for v in x]
        return str(x) if isinstance(x, Path) else x
    blob = json.dumps({k: conv(v) for k, v in sorted(parts.items())}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def step_generator(seed: int, step: int, stream: int = 0) -> torch.Generator:
    """A CPU generator that depends only on (seed, step, stream): resumed runs draw the same."""
    state = np.random.SeedSequence([seed, step, stream]).generate_state(1)[0]
    return torch.Generator().manual_seed(int(state))


def colour_jitter(image: torch.Tensor, amount: float, generator: torch.Generator) -> torch.Tensor:
    """Per-image brightness and contrast jitter of (N, 3, H, W) images in [0, 1]."""
    if amount <= 0:
        return image
    n = image.shape[0]
    b = (torch.rand(n, 1, 1, 1, generator=generator) * 2 - 1) * amount
    c = 1 + (torch.rand(n, 1, 1, 1, generator=generator) * 2 - 1) * amount
    mean = image.mean(dim=(1, 2, 3), keepdim=True)
    return ((image - mean) * c + mean + b).clamp(0, 1)


class Resumable:
    """Periodic checkpoints next to the final output; resume when the signature matches."""

    def __init__(self, ckpt_path, signature: str):
        self.path = Path(ckpt_path)
        self.signature = signature

    def load(self):
        if not self.path.exists():
            return None
        try:
            ck = load_checkpoint(self.path)
        except Exception as e:  # a damaged resume file only costs the steps since the start
            log.warning("%s: unreadable resume checkpoint (%s): starting afresh", self.path, e)
            return None
        if ck.get("signature") != self.signature:
            log.warning("%s is from another run (config or data changed): starting afresh", self.path)
            return None
        log.info("resuming from %s at step %d", self.path, ck["step"])
        return ck

    def save(self, model, model_cfg, step, **extra):
        save_checkpoint(self.path, model, model_cfg, step, {"signature": self.signature, **extra})

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)


class LossLog:
    """Losses to CSV (and to TensorBoard when it is installed)."""

    def __init__(self, path, resume_step: int = 0):
        self.path = Path(path) if path else None
        self.tb = None
        if self.path is None:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if resume_step and self.path.exists():  # drop rows after the checkpoint we resume from
            with self.path.open() as f:
                rows = [r for r in csv.DictReader(f) if int(r["step"]) < resume_step]
            self._write_rows(rows)
        elif self.path.exists():
            self.path.unlink()
        try:
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(str(self.path.parent / "tensorboard"))
        except Exception:  # tensorboard is optional
            self.tb = None

    def _write_rows(self, rows):
        if not rows:
            self.path.unlink(missing_ok=True)
            return
        with self.path.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)

    def write(self, row: dict) -> None:
        if self.path is None:
            return
        new = not self.path.exists()
        with self.path.open("a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(row))
            if new:
                w.writeheader()
            w.writerow(row)
        if self.tb is not None:
            for k, v in row.items():
                if k != "step":
                    self.tb.add_scalar(k, v, row["step"])

    def close(self) -> None:
        if self.tb is not None:
            self.tb.close()


def read_loss_csv(path) -> dict[str, np.ndarray]:
    """A loss CSV as column arrays (float; empty cells are NaN)."""
    with Path(path).open() as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path}: empty loss log")
    return {k: np.array([float(r[k]) if r[k] != "" else np.nan for r in rows]) for k in rows[0]}


def fit(*, desc: str, model: torch.nn.Module, params: list, data: torch.utils.data.Dataset, n_steps: int,
        step_fn: Callable[[int, dict], tuple[torch.Tensor, dict]], cfg, resumable: Resumable, log_csv,
        stateful: dict | None = None, on_fresh_start: Callable[[], None] | None = None,
        set_mode: Callable[[], None] | None = None, stop_after: int | None = None,
        stop_at: int | None = None) -> int:
    """The optimization loop shared by both stages, resumable from its periodic checkpoints.

    Args:
        desc: progress-bar and log label.
        model: the network (its whole state dict is checkpointed); params: the trained parameters.
        data: map-style dataset whose item ``step`` is that step's batch.
        n_steps: total optimizer steps.
        step_fn: ``(step, batch) -> (loss, stats)``; stats are floats for the loss CSV.
        cfg: a :class:`vpdr.train.TrainConfig` (optimizer, schedule, clipping, checkpoints, logging).
        resumable: where periodic checkpoints go and which signature they must carry.
        log_csv: loss CSV path (None = no log).
        stateful: extra objects with ``state_dict``/``load_state_dict`` to checkpoint (e.g. the
            :class:`vpdr.losses.ScaleTracker`), by name.
        on_fresh_start: called when no checkpoint is resumed (e.g. stage 2's bias initialization).
        set_mode: puts the model in its training mode (default ``model.train()``).
        stop_after: stop after this many steps of this call, without the final step count (tests).
        stop_at: stop once ``stop_at`` steps are done in total and save a resume checkpoint there, so
            that a later call with the same ``resumable`` continues exactly (stage 1's restarts).

    Returns:
        The number of steps done in total (``n_steps`` unless ``stop_after`` or ``stop_at`` cut the
        run short).
    """
    stateful = stateful or {}
    opt = make_optimizer(params, cfg)
    clip = group_params(params)
    sched = make_scheduler(opt, cfg)
    start, window = 0, []
    ck = resumable.load()
    if ck is not None:
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        sched.load_state_dict(ck["scheduler"])
        for name, obj in stateful.items():
            obj.load_state_dict(ck[name])
        start, window = int(ck["step"]), list(ck["window"])
    elif on_fresh_start is not None:
        on_fresh_start()
    loader = torch.utils.data.DataLoader(data, batch_size=None, sampler=range(start, n_steps),
                                         num_workers=cfg.num_workers)
    losses = LossLog(log_csv, resume_step=start)
    (set_mode or model.train)()
    decay_at = int(round((1.0 - cfg.decay_last) * n_steps))  # first step at a tenth of the lr
    t0, last = time.perf_counter(), start
    t_data = t_step = 0.0
    tick = time.perf_counter()
    bar = progress(range(start, n_steps), desc=desc, initial=start, total=n_steps)
    for step, batch in zip(bar, loader, strict=False):
        if stop_after is not None and step - start >= stop_after:
            break
        if stop_at is not None and step >= stop_at:
            break
        t1 = time.perf_counter()
        t_data += t1 - tick
        if cfg.decay_last > 0 and step == decay_at:
            for group in opt.param_groups:
                group["lr"] = max(group["lr"] * 0.1, cfg.min_lr)
        loss, stats = step_fn(step, batch)
        if not torch.isfinite(loss):
            raise FloatingPointError(f"{desc}: non-finite loss at step {step} ({stats}); lower train.lr")
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(clip, cfg.grad_clip)
        opt.step()
        window.append(float(loss.detach()))
        if len(window) == cfg.plateau_window:
            sched.step(float(np.mean(window)))
            window = []
        tick = time.perf_counter()
        t_step += tick - t1
        if step % cfg.log_every == 0 or step == n_steps - 1:
            losses.write({"step": step, "lr": opt.param_groups[0]["lr"], "loss": float(loss.detach()),
                          **stats, "seconds": time.perf_counter() - t0})
        last = step + 1
        if (last % cfg.checkpoint_every == 0 or last == stop_at) and last < n_steps:
            resumable.save(model, model.config, last, optimizer=opt.state_dict(),
                           scheduler=sched.state_dict(), window=window,
                           **{k: o.state_dict() for k, o in stateful.items()})
    losses.close()
    done = last - start
    if done:
        log.info("%s: steps %d-%d in %.0f s (%.3f s/step: data %.3f, step %.3f)", desc, start, last,
                 time.perf_counter() - t0, (t_data + t_step) / done, t_data / done, t_step / done)
    return last
