import json

import numpy as np
import pytest
import torch

from vpdr.data import DataConfig, PairBatches, list_usable_stores
from vpdr.io import SequenceData, write_store


def make_store(path, rng, N=7, H=24, W=32, units="metres"):
    R = np.tile(np.eye(3), (N, 1, 1))
    T = np.zeros((N, 3))
    T[:, 0] = np.arange(N)  # frame index readable from T
    write_store(path, SequenceData(
        K=np.tile(np.diag([30.0, 30.0, 1.0]), (N, 1, 1)) + np.array([[0, 0, 15.5], [0, 0, 11.5], [0, 0, 0]]),
        R=R, T=T, D=np.full((N, H, W), 2.0, np.float32), D_conf=np.ones((N, H, W), np.float32),
        images=rng.integers(0, 255, size=(N, H, W, 3), dtype=np.uint8), frame_ids=np.arange(N),
        category="car", sequence=path.stem, source="ground-truth", units=units))
    return path


def test_batches_are_deterministic_pairs_from_one_sequence(tmp_path, rng):
    stores = [make_store(tmp_path / f"s{i}.zarr", rng, units=u) for i, u in enumerate(["metres", "sfm-units"])]
    ds = PairBatches(stores, DataConfig(height=12, width=16, batch_size=5), seed=3, n_steps=10)
    b = ds[4]
    assert b["image"].shape == (5, 2, 3, 12, 16) and b["depth"].shape == (5, 2, 12, 16)
    assert b["K"].shape == (5, 2, 3, 3) and b["R"].shape == (5, 2, 3, 3) and b["T"].shape == (5, 2, 3)
    # intrinsics follow the resize (32x24 -> 16x12: fx halves, cx = 0.5 (15.5 + 0.5) - 0.5)
    assert torch.allclose(b["K"][0, 0, 0, 0], torch.tensor(15.0))
    assert torch.allclose(b["K"][0, 0, 0, 2], torch.tensor(7.5))
    assert (b["T"][:, 0, 0] != b["T"][:, 1, 0]).all()  # t != t'
    assert b["metric"].tolist() == [s == 0 for s in b["seq"].tolist()]
    b2 = PairBatches(stores, DataConfig(height=12, width=16, batch_size=5), seed=3, n_steps=10)[4]
    for k in b:
        assert torch.equal(b[k], b2[k])
    assert not torch.equal(ds[5]["T"], b["T"])


def test_max_frame_gap(tmp_path, rng):
    s = make_store(tmp_path / "s.zarr", rng, N=30)
    ds = PairBatches([s], DataConfig(height=12, width=16, batch_size=50, max_frame_gap=2), seed=0, n_steps=1)
    gap = (ds[0]["T"][:, 0, 0] - ds[0]["T"][:, 1, 0]).abs()
    assert gap.min() >= 1 and gap.max() <= 2


def test_quality_gate_filters_stores(tmp_path, rng):
    a, b = make_store(tmp_path / "a.zarr", rng), make_store(tmp_path / "b.zarr", rng)
    qa, qb = tmp_path / "a.json", tmp_path / "b.json"
    qa.write_text(json.dumps({"status": "ok"}))
    qb.write_text(json.dumps({"status": "excluded", "reason": "few frames"}))
    assert list_usable_stores([a, b], [qa, qb]) == [a]
    with pytest.raises(ValueError, match="no usable stores"):
        PairBatches([], DataConfig(), seed=0, n_steps=1)
