"""A complete config for a user's data folder, and the checks the workflow makes on one.

:func:`scan_data_root` reads ``<root>/<category>/<sequence>/`` (the README's data layout):
categories from the folder names, each sequence's layout (:func:`vpdr.ingest.detect_layout`) and
whether it has depth. :func:`init_config` turns that into a config that validates on its own
against ``workflow/schemas/config.schema.yaml``: ``modality: rgbd`` where every sequence has depth,
the held-out split (the last sequences in name order, as the DAG takes them), and
``categories.<c>.testset`` where ``<root>/<c>/testset/`` exists. It sets
``replace_workflow_config: true``: given with ``--configfile``, it replaces the workflow's own
``config.yaml`` (the toy demo) instead of being merged into it key by key (the Snakefile reads
the key). Command line: ``vpdr init-config DATA_ROOT [--out FILE]`` (:mod:`vpdr.cli`).

:func:`folder_config_error` is the workflow's check, before any job, that every category of a
``data.source: folder`` config has its folder; :func:`category_sequences` is the DAG's sequence
list of a category.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass, field
from pathlib import Path

import yaml

log = logging.getLogger(__name__)

TESTSET_DIR = "testset"
"""``<root>/<category>/testset/``: the category's single-image test set, never a sequence."""

CATEGORY_NAME = re.compile(r"^[a-z][a-z0-9_]*$")  # the schema's categories.propertyNames pattern

REPLACE_KEY = "replace_workflow_config"
"""Top-level config key: this config replaces the workflow's config.yaml (the Snakefile reads it)."""

DEFAULT_ABLATIONS = ["noprob", "nodepth", "noaug", "chamfer"]


def category_sequences(root, category: str) -> list[str]:
    """Sequence folder names of ``<root>/<category>/``, sorted: every sub-folder except hidden ones
    and :data:`TESTSET_DIR` (the DAG's sequence list; training takes the first ones)."""
    folder = Path(root) / category
    return sorted(p.name for p in folder.iterdir()
                  if p.is_dir() and not p.name.startswith(".") and p.name != TESTSET_DIR)


def sequence_has_depth(folder, layout: str) -> bool:
    """Whether a sequence folder in ``layout`` (:data:`vpdr.ingest.LAYOUTS`) holds depth frames:
    ``depth/`` images (project layout) or ``frame-NNNNNN.depth.png`` (7-Scenes); the other
    layouts are colour only."""
    from vpdr.io import sequence as seqio  # not at import: the workflow plans the DAG without torch

    folder = Path(folder)
    if layout == "project":
        depth = folder / seqio.DEPTH_DIR
        return depth.is_dir() and bool(seqio.list_frames(depth))
    if layout == "7scenes":
        return any(folder.glob("frame-*.depth.png"))
    return False


@dataclass
class CategoryScan:
    """What :func:`scan_data_root` found for one category."""

    sequences: list[str]
    layouts: dict[str, str]  # sequence -> layout, or "unknown" (the DAG excludes it with a reason)
    depth: dict[str, bool]  # sequence -> has depth frames
    testset: Path | None = None  # <root>/<category>/testset/, when present
    warnings: list[str] = field(default_factory=list)


def scan_data_root(root) -> dict[str, CategoryScan]:
    """Categories and sequences of a data folder ``<root>/<category>/<sequence>/``.

    Folders whose name is not a category name (lower-case letters, digits, ``_``; first a letter)
    and categories without a sequence folder are left out with a warning naming them.

    Raises:
        ValueError naming ``root`` when it is not a folder or holds no usable category.
    """
    from vpdr.ingest import detect_layout

    root = Path(root)
    if not root.is_dir():
        raise ValueError(f"{root}: not a folder (give the folder of <category>/<sequence>/ folders)")
    found: dict[str, CategoryScan] = {}
    for d in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")):
        if not CATEGORY_NAME.match(d.name):
            log.warning("%s: left out: %r is not a category name (lower-case letters, digits and _, "
                        "starting with a letter); rename the folder to use it", d, d.name)
            continue
        seqs = category_sequences(root, d.name)
        if not seqs:
            log.warning("%s: left out: no sequence folder in it (expected %s/<sequence>/video.mp4 or rgb/)",
                        d, d)
            continue
        scan = CategoryScan(seqs, {}, {})
        for s in seqs:
            try:
                scan.layouts[s] = detect_layout(d / s)
            except ValueError as e:
                scan.layouts[s] = "unknown"
                scan.warnings.append(f"{e}; the DAG will exclude it")
            scan.depth[s] = sequence_has_depth(d / s, scan.layouts[s])
        if (d / TESTSET_DIR).is_dir():
            scan.testset = (d / TESTSET_DIR).resolve()
        found[d.name] = scan
    if not found:
        raise ValueError(f"{root}: no category folder with sequences in it (expected "
                         f"{root}/<category>/<sequence>/, e.g. {root}/mug/kitchen_mug/video.mp4)")
    return found


def heldout_split(n: int, fraction: float) -> tuple[int, int]:
    """(n_train, n_heldout) of ``n`` sequences: ``round(fraction * n)`` held out, at least one when
    there are two or more sequences and at least one kept for training."""
    if not 0 <= fraction < 1:
        raise ValueError(f"heldout fraction: expected 0 <= f < 1, got {fraction}")
    held = 0 if n < 2 or fraction == 0 else min(n - 1, max(1, round(fraction * n)))
    return n - held, held


def init_config(root, heldout_fraction: float = 0.2, seed: int = 0,
                scans: dict[str, CategoryScan] | None = None) -> dict:
    """A complete config for the data folder ``root`` (every key the schema requires; the stage
    sections take the schema's defaults).

    Per category: ``modality`` ``rgbd`` when every sequence of a known layout has depth, else
    ``rgb`` (a mix is logged: RGBD tracking needs depth in every sequence); the held-out split of
    :func:`heldout_split`; ``n_test_images: 0`` (synthetic data only); ``testset`` where found.
    ``data.root`` and ``testset`` are absolute, so the config works from any working directory.
    ``scans``: :func:`scan_data_root` of ``root`` when already made.
    """
    scans = scan_data_root(root) if scans is None else scans
    categories = {}
    for name, scan in scans.items():
        for w in scan.warnings:
            log.warning("%s", w)
        known = [s for s in scan.sequences if scan.layouts[s] != "unknown"]
        with_depth = [s for s in known if scan.depth[s]]
        modality = "rgbd" if known and len(with_depth) == len(known) else "rgb"
        if with_depth and modality == "rgb":
            log.warning("category %s: %d of %d sequences have depth (%s): modality rgb (COLMAP) for all, as "
                        "RGBD tracking needs depth in every sequence; put the others in another category "
                        "to track the RGBD ones", name, len(with_depth), len(known), ", ".join(with_depth))
        n_train, n_held = heldout_split(len(scan.sequences), heldout_fraction)
        c = {"modality": modality, "n_train_sequences": n_train, "n_heldout_sequences": n_held,
             "n_test_images": 0}
        if scan.testset is not None:
            c["testset"] = str(scan.testset)
        categories[name] = c
    return {
        REPLACE_KEY: True,
        "seed": int(seed),
        "data": {"source": "folder", "root": str(Path(root).resolve()), "layout": "auto"},
        "categories": categories,
        "training_stores": "recon",
        "ablations": list(DEFAULT_ABLATIONS),
    }


def config_text(config: dict, scans: dict[str, CategoryScan] | None = None) -> str:
    """The config as YAML with a header saying where it came from and, per category, which
    sequences train and which are held out."""
    lines = [
        f"# vpdr config for the data folder {config['data']['root']} (written by `vpdr init-config`).",
        "# Complete on its own: with --configfile it replaces the workflow's config.yaml (the toy demo)",
        f"# instead of being merged into it ({REPLACE_KEY}). Every other section (frames, sfm, model,",
        "# train, ...) takes its default from workflow/schemas/config.schema.yaml; add keys to change them.",
    ]
    for name, c in config["categories"].items():
        seqs = scans[name].sequences if scans else None
        if seqs:
            n = c["n_train_sequences"]
            held = ", ".join(seqs[n:]) or "none"
            lines.append(f"# {name} ({c['modality']}): train {', '.join(seqs[:n])}; held out {held}")
    return "\n".join(lines) + "\n" + yaml.safe_dump(config, sort_keys=False)


def folder_config_error(config: dict) -> str | None:
    """Why a ``data.source: folder`` config cannot be planned, or None.

    Names ``data.root`` when it is unset or not a folder, and every category without its folder
    ``<root>/<category>/``, with the two ways out: the categories came from the workflow's
    config.yaml merged under a ``--configfile`` (Snakemake merges config files key by key), or
    they are the user's and need their folders.
    """
    data = config.get("data") or {}
    if data.get("source") != "folder":
        return None
    root = data.get("root")
    if not root:
        return ("data.root: not set; data.source 'folder' reads <data.root>/<category>/<sequence>/ "
                "(`vpdr init-config DATA_ROOT --out FILE` writes a complete config for a folder)")
    root = Path(root)
    if not root.is_dir():
        return f"data.root: {root} is not a folder (data.source 'folder' reads <data.root>/<category>/<sequence>/)"
    missing = [c for c in config.get("categories") or {} if not (root / c).is_dir()]
    if not missing:
        return None
    present = sorted(p.name for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))
    names = ", ".join(repr(c) for c in missing)
    return (
        f"data.root: no folder {root}/<category> for categories {names} (folders there: "
        f"{', '.join(present) or 'none'}). Either\n"
        f"  - {names} came from the workflow's config.yaml (the toy demo), merged key by key under your "
        f"--configfile: put `{REPLACE_KEY}: true` in your config file (`vpdr init-config` writes it) or "
        "pass --replace-workflow-config to snakemake, so that only your config files count; or\n"
        f"  - they are yours: add their folders {root}/<category>/<sequence>/, or remove them from "
        "categories in your config file."
    )
