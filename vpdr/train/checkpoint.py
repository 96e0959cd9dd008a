"""Checkpoints: one ``torch.save`` file of tensors and plain Python values, so it loads with
``torch.load(weights_only=True)`` (no pickled classes, no arbitrary code on load).

Keys: ``format`` ("vpdr-checkpoint-1"), ``model`` (state dict), ``model_config``
(:meth:`vpdr.models.ModelConfig.to_dict`), ``step``, and per producer: ``stage`` (1, 2, "vpnet",
"berhu"), ``scale`` (the :class:`vpdr.losses.ScaleTracker` state), ``sequences`` (training sequence
names), ``metric`` (their metric flags), ``K_train`` (median training intrinsics at the network
input size), ``train_e_R_rel_deg``, ``train_winding`` (stage 1: how many times each training video's
answers go round per walk-around, :func:`vpdr.train.monitor.winding`), for stage 1 ``seed`` (the
seed it went on with) and ``restarts`` ({seed: score} of :func:`vpdr.train.stage1.choose_restart`,
empty without restarts);
periodic (resume) checkpoints add ``signature``, ``optimizer``, ``scheduler``, ``window``.
"""

from __future__ import annotations

import os
import pickle
from pathlib import Path

import torch

from vpdr.models import ModelConfig, VpDRNet

FORMAT = "vpdr-checkpoint-1"


class CheckpointError(ValueError):
    """A checkpoint that is missing, unreadable, of another format or of another network config."""


def save_checkpoint(path, model: torch.nn.Module, model_cfg: ModelConfig, step: int, extra: dict) -> None:
    """Write atomically (temporary name, then rename): a killed job never leaves half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    torch.save({"format": FORMAT, "model": model.state_dict(), "model_config": model_cfg.to_dict(),
                "step": int(step), **extra}, tmp)
    os.replace(tmp, path)


def load_checkpoint(path) -> dict:
    """Load a checkpoint dict with ``weights_only=True``.

    Raises:
        FileNotFoundError for a missing file; :class:`CheckpointError` (a ValueError) naming the file
        for one that is not a vpdr checkpoint.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: checkpoint not found (train it with `snakemake ... {path}`)")
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, OSError, AttributeError, ValueError) as e:
        raise CheckpointError(f"{path}: not a readable vpdr checkpoint ({type(e).__name__}: "
                              f"{str(e).splitlines()[0] if str(e) else ''})") from e
    if not isinstance(ck, dict) or ck.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a vpdr checkpoint (format "
                              f"{ck.get('format') if isinstance(ck, dict) else type(ck).__name__!r}, "
                              f"expected {FORMAT!r})")
    return ck


def load_model(path, expect: ModelConfig | None = None) -> tuple[VpDRNet, dict]:
    """A trained VpDR-Net in eval mode, and its checkpoint dict (scale tracker, step, ...).

    Args:
        expect: if given, the checkpoint's model config must equal it (a checkpoint of another
            config is refused by name rather than loaded into the wrong network).

    Raises:
        FileNotFoundError, or :class:`CheckpointError` naming the file and, for a checkpoint of
        another config, the differing keys.
    """
    ck = load_checkpoint(path)
    if ck.get("stage") == "vpnet":
        raise CheckpointError(f"{path}: a VPNet baseline checkpoint, not a VpDR-Net one")
    try:
        cfg = ModelConfig.from_dict(ck["model_config"])
    except (KeyError, TypeError, ValueError) as e:
        raise CheckpointError(f"{path}: checkpoint of another model config ({e})") from e
    if expect is not None and expect.to_dict() != cfg.to_dict():
        theirs = cfg.to_dict()
        diff = sorted(k for k, v in expect.to_dict().items() if theirs.get(k) != v)
        want = expect.to_dict()
        raise CheckpointError(f"{path}: checkpoint of another model config (differs in "
                              + ", ".join(f"{k}: {theirs.get(k)!r} vs expected {want[k]!r}" for k in diff)
                              + ")")
    model = VpDRNet(cfg, load_pretrained=False)  # the checkpoint holds the trunk's weights: one read
    try:
        model.load_state_dict(ck["model"])
    except RuntimeError as e:  # weights that do not fit the network their config builds
        raise CheckpointError(f"{path}: its weights do not match its model config "
                              f"({str(e).splitlines()[0]})") from e
    model.eval()
    return model, ck
