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


# --- config schema generated from the stage dataclasses --------------------------------------
# Each stage's options are a dataclass next to its code; the schema's stage sections are derived
# from those dataclasses (types, defaults and the comment or docstring of each field), so the two
# cannot drift apart. `python -m vpdr.workflow schema` rewrites workflow/schemas/config.schema.yaml
# and a test checks the committed file is current.

import dataclasses  # noqa: E402
import importlib  # noqa: E402
import inspect  # noqa: E402
import io  # noqa: E402
import tokenize  # noqa: E402
import types  # noqa: E402
import typing  # noqa: E402

# config section -> "module:Class"; the order is the order of the stages
STAGE_SECTIONS = {
    "synth": "vpdr.synth:SynthConfig",
    "ingest": "vpdr.ingest:IngestConfig",
    "frames": "vpdr.frames:FramesConfig",
    "sfm": "vpdr.reconstruct.sfm:SfMConfig",
    "dense": "vpdr.reconstruct.dense:DenseConfig",
    "rgbd": "vpdr.reconstruct.rgbd:RGBDConfig",
    "fuse": "vpdr.reconstruct.fuse:FuseConfig",
    "quality": "vpdr.reconstruct.quality:QualityConfig",
    "model": "vpdr.models:ModelConfig",
    "train": "vpdr.train:TrainConfig",
    "augment": "vpdr.augment:AugmentConfig",
    "align": "vpdr.baselines.align:AlignConfig",
    "baselines": "vpdr.baselines.train:BaselineConfig",
    "evaluate": "vpdr.evaluate.run:EvalConfig",
    "figures": "vpdr.evaluate.figures:FigureConfig",
}
# runtime settings that come from the rule (``threads:``), never from config.yaml
RUNTIME_FIELDS = {"threads", "num_workers"}


def stage_class(section: str):
    mod, name = STAGE_SECTIONS[section].split(":")
    return getattr(importlib.import_module(mod), name)


def _field_docs(cls) -> dict[str, str]:
    """Descriptions of a dataclass's fields from its source: a string right after the field,
    else a trailing comment, else the comment lines right above it."""
    src = inspect.getsource(cls)
    lines = src.splitlines()
    docs: dict[str, str] = {}
    comments: dict[int, str] = {}
    for tok in tokenize.generate_tokens(io.StringIO(src).readline):
        if tok.type == tokenize.COMMENT:
            comments[tok.start[0]] = tok.string.lstrip("#").strip()
    names = {f.name for f in dataclasses.fields(cls)}
    for i, line in enumerate(lines, start=1):
        s = line.strip()
        name = s.split(":")[0].strip() if ":" in s else ""
        if name not in names or not line.startswith("    ") or line.startswith("     "):
            continue
        doc = ""
        nxt = lines[i].strip() if i < len(lines) else ""
        if nxt.startswith(('"""', "'''", '"', "'")):
            q = nxt[:3] if nxt[:3] in ('"""', "'''") else nxt[0]
            body, j = nxt[len(q):], i
            while q not in body:
                j += 1
                body += " " + lines[j].strip()
            doc = body[: body.index(q)]
        elif i in comments and not s.startswith("#"):
            doc, j = comments[i], i + 1
            while j <= len(lines) and lines[j - 1].strip().startswith("#   "):  # continued comment
                doc += " " + lines[j - 1].strip().lstrip("#").strip()
                j += 1
        else:
            above, j = [], i - 1
            while j >= 1 and lines[j - 1].strip().startswith("#") \
                    and not lines[j - 1].strip().startswith("#   "):
                above.insert(0, lines[j - 1].strip().lstrip("#").strip())
                j -= 1
            doc = " ".join(above)
            prev = lines[i - 2].strip().split(":")[0].strip() if i >= 2 else ""
            if not doc and prev in docs:  # a field in the same block as the one above shares its comment
                doc = docs[prev]
        docs[name] = " ".join(doc.split())
    return docs


def _json_type(hint) -> dict:
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(hint)
        kinds = []
        for a in args:
            t = _json_type(a).get("type", [])
            kinds += t if isinstance(t, list) else [t]
        return {"type": sorted(set(kinds), key=kinds.index)}
    if hint is type(None):
        return {"type": "null"}
    if hint is bool:
        return {"type": "boolean"}
    if hint is int:
        return {"type": "integer"}
    if hint is float:
        return {"type": "number"}
    if hint is str:
        return {"type": "string"}
    if hint is tuple or origin is tuple or hint is list or origin is list:
        return {"type": "array"}
    if hint is dict or origin is dict:
        return {"type": "object"}
    if origin is typing.Literal:
        return {"enum": list(typing.get_args(hint))}
    raise TypeError(f"no JSON type for {hint!r}")


def _default(f: dataclasses.Field):
    if f.default is not dataclasses.MISSING:
        v = f.default
    elif f.default_factory is not dataclasses.MISSING:
        v = f.default_factory()
    else:
        return None
    return list(v) if isinstance(v, tuple) else v


def dataclass_schema(cls, description: str) -> dict:
    """JSON schema of one stage section: every field with type, default and description."""
    hints = typing.get_type_hints(cls)
    docs = _field_docs(cls)
    props = {}
    for f in dataclasses.fields(cls):
        if f.name in RUNTIME_FIELDS:
            continue
        p = _json_type(hints[f.name])
        p["description"] = docs.get(f.name) or f.name.replace("_", " ")
        p["default"] = _default(f)
        props[f.name] = p
    return {"type": "object", "additionalProperties": False, "description": description,
            "default": {}, "properties": props}


def build_config_schema(base_path) -> dict:
    """The whole config schema: the hand-written top of ``base_path`` plus generated stages."""
    schema = yaml.safe_load(Path(base_path).read_text())
    schema.setdefault("$defs", {})
    for section, target in STAGE_SECTIONS.items():
        cls = stage_class(section)
        doc = (inspect.getdoc(cls) or "").split("\n")[0]
        schema["$defs"][section] = dataclass_schema(cls, f"{doc} ({target.replace(':', '.')})")
        schema["properties"][section] = {"$ref": f"#/$defs/{section}", "default": {}}
    return schema


def schema_yaml(base_path) -> str:
    head = ("# GENERATED by `python -m vpdr.workflow schema` from workflow/schemas/config.base.yaml\n"
            "# and the stage dataclasses (vpdr.workflow.STAGE_SECTIONS). Do not edit by hand.\n")
    return head + yaml.safe_dump(build_config_schema(base_path), sort_keys=False, width=100)


def _main(argv=None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m vpdr.workflow")
    p.add_argument("command", choices=["schema"])
    p.add_argument("--base", default="workflow/schemas/config.base.yaml")
    p.add_argument("--out", default="workflow/schemas/config.schema.yaml")
    a = p.parse_args(argv)
    Path(a.out).write_text(schema_yaml(a.base))
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
