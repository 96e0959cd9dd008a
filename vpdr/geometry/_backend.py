"""Tiny NumPy/torch dispatch used by the geometry functions."""

from __future__ import annotations

import numpy as np
import torch


def is_torch(x) -> bool:
    return isinstance(x, torch.Tensor)


def xp_norm(x, axis=-1, keepdims=False):
    if is_torch(x):
        return torch.linalg.norm(x, dim=axis, keepdim=keepdims)
    return np.linalg.norm(x, axis=axis, keepdims=keepdims)


def xp_stack(xs, axis=-1):
    if is_torch(xs[0]):
        return torch.stack(xs, dim=axis)
    return np.stack(xs, axis=axis)


def xp_cat(xs, axis=-1):
    if is_torch(xs[0]):
        return torch.cat(xs, dim=axis)
    return np.concatenate(xs, axis=axis)


def check_shape(name: str, x, tail: tuple[int, ...]) -> None:
    """Raise ``ValueError`` unless ``x.shape`` ends with ``tail``."""
    shape = tuple(x.shape)
    if len(shape) < len(tail) or shape[len(shape) - len(tail):] != tail:
        want = "(..., " + ", ".join(map(str, tail)) + ")"
        raise ValueError(f"{name}: expected shape {want}, got {shape}")
