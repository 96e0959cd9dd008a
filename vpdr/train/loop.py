"""Shared pieces of both training stages: optimizer, plateau schedule, resume, loss log."""

from __future__ import annotations

import csv
import hashlib
import json
import logging
from pathlib import Path

import numpy as np
import torch

from vpdr.config import to_dict
from vpdr.train.checkpoint import load_checkpoint, save_checkpoint

log = logging.getLogger(__name__)


def make_optimizer(params, cfg):
    if cfg.optimizer == "adam":
        return torch.optim.Adam(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    return torch.optim.SGD(params, lr=cfg.lr, momentum=cfg.momentum, weight_decay=cfg.weight_decay)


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
    return torch.Generator().manual_seed(int(np.random.SeedSequence([seed, step, stream]).generate_state(1)[0]))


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
        ck = load_checkpoint(self.path)
        if ck.get("signature") != self.signature:
            log.warning("%s is from another run (config or data changed): starting afresh", self.path)
            return None
        log.info("resuming from %s at step %d", self.path, ck["step"])
        return ck

    def save(self, model, model_cfg, step, **extra):
        save_checkpoint(self.path, model, model_cfg, step, {"signature": self.signature, **extra})


class LossLog:
    """Losses to CSV (and to TensorBoard when it is installed)."""

    def __init__(self, path, resume_step: int = 0):
        self.path = Path(path) if path else None
        self.rows_kept = 0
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
