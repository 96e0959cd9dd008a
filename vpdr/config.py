"""Typed stage configs built from the (already schema-validated) config.yaml sections.

Each stage's options are a dataclass next to the code that uses them; this module only turns a
plain dict into such a dataclass, refusing unknown keys by name (nothing falls back silently).
"""

from __future__ import annotations

import dataclasses
import typing
from typing import Any, TypeVar

T = TypeVar("T")


def from_dict(cls: type[T], d: dict[str, Any] | None, where: str = "config") -> T:
    """Build dataclass ``cls`` from ``d``; nested dataclass fields are built recursively.

    Raises:
        ValueError naming ``where.key`` for a key that ``cls`` does not have.
    """
    if d is None:
        return cls()
    if not isinstance(d, dict):
        raise ValueError(f"{where}: expected a mapping, got {type(d).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for key, value in d.items():
        if key not in fields:
            raise ValueError(f"{where}.{key}: unknown key (known: {', '.join(sorted(fields))})")
        hint = hints.get(key)
        if dataclasses.is_dataclass(hint) and isinstance(value, dict):
            value = from_dict(hint, value, f"{where}.{key}")
        elif isinstance(value, list) and _is_tuple_hint(hint):
            value = tuple(value)
        kwargs[key] = value
    return cls(**kwargs)


def _is_tuple_hint(hint) -> bool:
    return hint is tuple or typing.get_origin(hint) is tuple


def to_dict(obj) -> dict[str, Any]:
    """Dataclass to a plain dict (tuples become lists), e.g. to store next to a checkpoint."""
    def conv(x):
        if isinstance(x, tuple):
            return [conv(v) for v in x]
        if isinstance(x, dict):
            return {k: conv(v) for k, v in x.items()}
        return x
    return conv(dataclasses.asdict(obj))
