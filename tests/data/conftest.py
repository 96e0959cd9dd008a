"""A small synthetic walk-around per category for the object-crop tests: an oracle store (ground truth
in a random per-sequence gauge), the generator's cloud moved into the store's gauge, and a cloud fused
from the store's own depth (what a reconstruction gives: no ground truth in it)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import open3d as o3d
import pytest

from vpdr.io import open_store
from vpdr.io import sequence as seqio
from vpdr.reconstruct.fuse import FuseConfig, fuse_pointcloud, write_ply
from vpdr.synth import SynthConfig, canonical_to_store, generate_sequence, write_oracle_store

FRAMES, HEIGHT, WIDTH = 10, 120, 160


def make_object_store(root: Path, category: str, index: int = 0, seed: int = 0) -> dict:
    """Render one sequence; returns store, gt_cloud, fused_cloud (PLY paths, store gauge)."""
    cfg = SynthConfig(height=HEIGHT, width=WIDTH, n_frames=(FRAMES, FRAMES), max_step_deg=0.0, gt_points=4000)
    name = f"seq{index:03d}"
    seq, gt = root / category / "sequences" / name, root / category / "ground_truth" / name
    generate_sequence(category, index, seq, gt, cfg, seed=seed)
    store = write_oracle_store(seq, gt, root / "stores" / category / f"{name}.zarr", category=category,
                               sequence=name, modality="rgb" if category == "car" else "rgbd", seed=seed)
    st = open_store(store)
    g = st.attrs["quality"]["oracle_gauge"]
    x = np.asarray(o3d.io.read_point_cloud(str(gt / seqio.POINTS)).points)
    y = canonical_to_store(x, g)
    clouds = root / "clouds" / category
    clouds.mkdir(parents=True, exist_ok=True)
    write_ply(clouds / f"{name}.gt.ply", y)
    fused, _ = fuse_pointcloud(st["D"][...], st["D_conf"][...], st["K"][...], st["R"][...], st["T"][...],
                               FuseConfig(n_points=10000))
    write_ply(clouds / f"{name}.ply", fused)
    return {"store": store, "gt_cloud": clouds / f"{name}.gt.ply", "fused_cloud": clouds / f"{name}.ply"}


@pytest.fixture(scope="session")
def object_stores(tmp_path_factory) -> dict:
    """{category: make_object_store(...)} for one car and one chair (~3 s)."""
    root = tmp_path_factory.mktemp("objects")
    return {c: make_object_store(root, c) for c in ("car", "chair")}
