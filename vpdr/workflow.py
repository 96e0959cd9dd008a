"""Helpers for the Snakemake workflow that are worth testing without Snakemake."""

from __future__ import annotations

from pathlib import Path

import yaml
from jsonschema import Draft202012Validator


def config_errors(config: dict, schema_path) -> list[str]:
    """Every schema violation of ``config`` as ``"dotted.key.path: message"``, sorted by path.

    Snakemake's ``validate`` reports only the first error and not where it is nested; this
    names the key, e.g. ``categories.car.modalty: Additional properties are not allowed``.
    """
    schema = yaml.safe_load(Path(schema_path).read_text())
    validator = Draft202012Validator(schema)
    out = []
    for err in sorted(validator.iter_errors(config), key=lambda e: list(map(str, e.absolute_path))):
        where = ".".join(str(p) for p in err.absolute_path) or "(top level)"
        out.append(f"{where}: {err.message}")
    return out
