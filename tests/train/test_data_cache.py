"""The training loader's frame cache (vpdr.data.PairBatches): batches are identical with and without
it, its size stays within ``cache_mb``, and at most OPEN_STORES stores are held open."""

from __future__ import annotations

import numpy as np
import torch

import vpdr.data.pairs as pairs
from vpdr.data import DataConfig, PairBatches, frame_to_input
from vpdr.io import open_store


def test_cached_batches_equal_uncached_ones(toy_data):
    store, _ = toy_data
    cold = PairBatches([store], DataConfig(30, 40, 6, cache_mb=0), seed=2, n_steps=50)
    warm = PairBatches([store], DataConfig(30, 40, 6), seed=2, n_steps=50)
    for step in (0, 1, 7, 0, 1):  # the second visits of 0 and 1 are cache hits
        a, b = cold[step], warm[step]
        assert a.keys() == b.keys()
        for k in a:
            assert torch.equal(a[k], b[k]), k
    assert len(cold._cache) == 0 and len(warm._cache) > 0
    # and equal to frame_to_input on the store's own frame
    st = open_store(store)
    si, t, u = warm.draw_pairs(7)[0]
    x = frame_to_input(st["images"][t], st["K"][t], 30, 40, st["D"][t], st["D_conf"][t])
    for k in ("image", "K", "depth", "conf"):
        assert torch.equal(warm[7][k][0, 0], x[k]), k
    np.testing.assert_array_equal(warm[7]["frame"][0].numpy(), [t, u])


def test_cache_and_open_stores_stay_bounded(toy_data, monkeypatch):
    store, _ = toy_data
    per_frame = 30 * 40 * 3 + 2 * 30 * 40 * 4 + 9 * 4 + 9 * 4 + 3 * 4  # image u8, depth+conf f32, K, R, T
    ds = PairBatches([store], DataConfig(30, 40, 8, cache_mb=10 * per_frame / 2**20), seed=0, n_steps=100)
    for step in range(20):
        ds[step]
        assert ds._cache_bytes <= ds.cfg.cache_mb * 2**20
        assert ds._cache_bytes == sum(sum(v.nbytes for v in e.values()) for e in ds._cache.values())
    assert len(ds._cache) == 10
    monkeypatch.setattr(pairs, "OPEN_STORES", 2)
    many = PairBatches([store] * 5, DataConfig(30, 40, 8, cache_mb=0), seed=0, n_steps=10)
    for step in range(5):
        many[step]
        assert len(many._open) <= 2


def test_worker_processes_see_the_same_batches(toy_data):
    """With DataLoader workers (train.num_workers) each worker opens its own stores and cache."""
    store, _ = toy_data
    ds = PairBatches([store], DataConfig(30, 40, 4), seed=1, n_steps=6)
    loader = torch.utils.data.DataLoader(ds, batch_size=None, sampler=range(2, 6), num_workers=1)
    got = list(loader)
    assert len(got) == 4 and len(ds._open) == 0  # nothing was opened in this process
    for step, b in zip(range(2, 6), got, strict=True):
        ref = ds[step]
        assert all(torch.equal(b[k], ref[k]) for k in ref)
