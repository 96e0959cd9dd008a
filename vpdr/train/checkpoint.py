"""Checkpoints: one ``torch.save`` file of tensors and plain Python values, so it loads with
``torch.load(weights_only=True)`` (no pickled classes, no arbitrary code on load)."""

from __future__ import annotations

import os
from pathlib import Path

import torch

from vpdr.models import ModelConfig, VpDRNet

FORMAT = "vpdr-checkpoint-1"


def save_checkpoint(path, model: torch.nn.Module, model_cfg: ModelConfig, step: int, extra: dict) -> None:
    """Write atomically (temporary name, then rename): a killed job never leaves half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    torch.save({"format": FORMAT, "model": model.state_dict(), "model_config": model_cfg.to_dict(),
                "step": int(step), **extra}, tmp)
    os.replace(tmp, path)


def load_checkpoint(path) -> dict:
    """Load a checkpoint dict; a clear error for a missing file or another format."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: checkpoint not found (train it with `snakemake ... {path}`)")
    ck = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(ck, dict) or ck.get("format") != FORMAT:
        raise ValueError(f"{path}: not a vpdr checkpoint (format {ck.get('format') if isinstance(ck, dict) else '?'})")
    return ck


def load_model(path, expect: ModelConfig | None = None) -> tuple[VpDRNet, dict]:
    """A trained network in eval mode, and its checkpoint dict (scale tracker, step, ...).

    Args:
        expect: if given, the checkpoint's model config must equal it (a checkpoint of another
            config is refused by name rather than loaded into the wrong network).
    """
    ck = load_checkpoint(path)
    cfg = ModelConfig.from_dict(ck["model_config"])
    if expect is not None and expect.to_dict() != cfg.to_dict():
        diff = sorted(k for k, v in expect.to_dict().items() if cfg.to_dict().get(k) != v)
        raise ValueError(f"{path}: checkpoint of another model config (differs in {', '.join(diff)})")
    model = VpDRNet(cfg)
    model.load_state_dict(ck["model"])
    model.eval()
    return model, ck
