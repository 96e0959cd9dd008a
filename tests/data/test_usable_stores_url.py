"""list_usable_stores keeps fsspec URLs intact (issue 8: stores through file://, s3://, gs:// URLs)."""

import json
from pathlib import Path

import numpy as np

from vpdr.data import DataConfig, PairBatches, list_usable_stores
from vpdr.io import SequenceData, write_store


def _store(url, rng, N=4, H=12, W=16):
    T = np.zeros((N, 3))
    T[:, 0] = np.arange(N)
    write_store(url, SequenceData(
        K=np.tile(np.array([[20.0, 0, 7.5], [0, 20.0, 5.5], [0, 0, 1]]), (N, 1, 1)),
        R=np.tile(np.eye(3), (N, 1, 1)), T=T, D=np.full((N, H, W), 2.0, np.float32),
        D_conf=np.ones((N, H, W), np.float32), images=rng.integers(0, 255, (N, H, W, 3), dtype=np.uint8),
        frame_ids=np.arange(N), category="car", sequence="s", source="ground-truth", units="metres"))
    return url


def test_file_urls_stay_urls_and_are_read(tmp_path, rng):
    a = _store(f"file://{tmp_path}/stores/a.zarr", rng)
    b = _store(f"file://{tmp_path}/stores/b.zarr", rng)
    (tmp_path / "a.json").write_text(json.dumps({"status": "ok"}))
    (tmp_path / "b.json").write_text(json.dumps({"status": "excluded", "reason": "few frames"}))
    qa, qb = f"file://{tmp_path}/a.json", f"file://{tmp_path}/b.json"  # quality files as URLs too
    usable = list_usable_stores([a, b], [qa, qb])
    assert usable == [a]  # the URL string, unchanged (pathlib would turn file:///x into file:/x)
    assert list_usable_stores([a, b]) == [a, b]
    # the kept URL opens: the training dataset reads its frames (T[:, 0] is the frame index)
    batch = PairBatches(usable, DataConfig(height=6, width=8, batch_size=3), seed=0, n_steps=1)[0]
    assert set(batch["T"][:, :, 0].flatten().tolist()) <= {0.0, 1.0, 2.0, 3.0}
    # local paths still come back as Path objects, mixed with URLs in one call
    local = _store(tmp_path / "c.zarr", rng)
    out = list_usable_stores([str(local), a], [tmp_path / "a.json", qa])
    assert out == [Path(local), a] and isinstance(out[0], Path)
