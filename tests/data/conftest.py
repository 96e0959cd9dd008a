"""A small synthetic walk-around per category for the object-crop tests: an oracle store (ground truth
in a random per-sequence gauge), the generator's cloud moved into the store's gauge, and a cloud fused
from the store's own depth (what a reconstruction gives: no ground truth in it)."""

from __future__ import annotations

from pathlib import Path

import pytest

from vpdr.io import open_store
from vpdr.reconstruct.fuse import FuseConfig, fuse_pointcloud, write_ply
from vpdr.synth import SynthConfig, render_oracle_sequence

FRAMES, HEIGHT, WIDTH = 10, 120, 160


def make_object_store(root: Path, category: str, index: int = 0, seed: int = 0) -> dict:
    """Render one sequence; returns store, gt_cloud, fused_cloud (PLY paths, store gauge)."""
    cfg = SynthConfig(height=HEIGHT, width=WIDTH, n_frames=(FRAMES, FRAMES), max_step_deg=0.0, gt_points=4000)
    store, gt_cloud = render_oracle_sequence(root, category, index, cfg, seed=seed)
    st = open_store(store)
    name = f"seq{index:03d}"
    clouds = gt_cloud.parent
    fused, _ = fuse_pointcloud(st["D"][...], st["D_conf"][...], st["K"][...], st["R"][...], st["T"][...],
                               FuseConfig(n_points=10000))
    write_ply(clouds / f"{name}.ply", fused)
    return {"store": store, "gt_cloud": gt_cloud, "fused_cloud": clouds / f"{name}.ply"}


@pytest.fixture(scope="session")
def object_stores(tmp_path_factory) -> dict:
    """{category: make_object_store(...)} for one car and one chair (~3 s)."""
    root = tmp_path_factory.mktemp("objects")
    return {c: make_object_store(root, c) for c in ("car", "chair")}


@pytest.fixture(scope="session")
def object_data(object_stores) -> tuple[list, list]:
    """(stores, fused clouds) of the car and the chair, in the order PairBatches takes them."""
    return ([object_stores[c]["store"] for c in ("car", "chair")],
            [object_stores[c]["fused_cloud"] for c in ("car", "chair")])
