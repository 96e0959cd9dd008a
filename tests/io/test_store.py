import multiprocessing as mp
import os
import signal
import time

import numpy as np
import pytest
import zarr

from vpdr.io import SequenceData, StoreError, open_store, read_store, write_store


def make_data(rng, N=6, H=12, W=16, masks=True):
    return SequenceData(
        K=np.tile(np.diag([20.0, 21.0, 1.0]), (N, 1, 1)),
        R=np.tile(np.eye(3), (N, 1, 1)),
        T=rng.normal(size=(N, 3)),
        D=rng.uniform(1, 2, size=(N, H, W)).astype(np.float32),
        D_conf=rng.uniform(0, 1, size=(N, H, W)).astype(np.float32),
        images=rng.integers(0, 255, size=(N, H, W, 3), dtype=np.uint8),
        frame_ids=np.arange(N) * 3,
        category="car", sequence="seq000", source="colmap", units="sfm-units",
        quality={"registered_fraction": np.float64(0.95), "n_models": 1},
        masks=rng.uniform(size=(N, H, W)) > 0.5 if masks else None,
    )


def test_store_round_trip_is_exact(tmp_path, rng):
    d = make_data(rng)
    write_store(tmp_path / "s.zarr", d)
    r = read_store(tmp_path / "s.zarr")
    for name in ("K", "R", "T", "D", "D_conf", "images", "frame_ids", "masks"):
        a, b = getattr(d, name), getattr(r, name)
        assert a.dtype == b.dtype or name == "frame_ids"
        np.testing.assert_array_equal(a, b)
    assert r.quality == {"registered_fraction": 0.95, "n_models": 1}
    s = open_store(tmp_path / "s.zarr")
    assert s.attrs["units"] == "sfm-units" and not s.metric_scale
    assert "world-to-camera" in s.attrs["pose_convention"]
    assert s.frame(2)["frame_id"] == 6


def test_all_zero_frames_still_count_as_written(tmp_path, rng):
    d = make_data(rng, masks=False)
    d.T[:] = 0.0
    write_store(tmp_path / "z.zarr", d)
    np.testing.assert_array_equal(read_store(tmp_path / "z.zarr").T, 0.0)


def test_rewrite_replaces_existing_store(tmp_path, rng):
    write_store(tmp_path / "s.zarr", make_data(rng, N=6))
    write_store(tmp_path / "s.zarr", make_data(rng, N=3))
    assert len(open_store(tmp_path / "s.zarr")) == 3


def test_incomplete_store_is_refused_by_name(tmp_path, rng):
    d = make_data(rng)
    write_store(tmp_path / "s.zarr", d)
    # Simulate a writer that died: drop one chunk of D.
    chunk = next((tmp_path / "s.zarr" / "D" / "c").rglob("*"))
    while chunk.is_dir():
        chunk = next(chunk.iterdir())
    chunk.unlink()
    with pytest.raises(StoreError, match=r"s\.zarr: array 'D' has 5 of 6 chunks"):
        open_store(tmp_path / "s.zarr")


def _slow_writer(path, seed):
    d = make_data(np.random.default_rng(seed), N=200, H=64, W=64)
    write_store(path, d)


def test_killed_writer_leaves_no_store(tmp_path):
    """A writer killed mid-way leaves only its temporary folder, never the final name."""
    target = tmp_path / "k.zarr"
    p = mp.get_context("spawn").Process(target=_slow_writer, args=(str(target), 0))
    p.start()
    deadline = time.time() + 60
    while time.time() < deadline and not any(tmp_path.glob(".k.zarr.tmp-*")):
        time.sleep(0.01)
    os.kill(p.pid, signal.SIGKILL)
    p.join()
    assert not target.exists()
    with pytest.raises(StoreError, match="does not exist"):
        open_store(target)


def test_store_without_complete_flag_is_refused(tmp_path):
    g = zarr.open_group(str(tmp_path / "x.zarr"), mode="w")
    g.attrs["schema_version"] = 1
    with pytest.raises(StoreError, match="incomplete"):
        open_store(tmp_path / "x.zarr")


def test_validate_names_the_bad_field(tmp_path, rng):
    d = make_data(rng)
    d.T = d.T[:, :2]
    with pytest.raises(ValueError, match=r"T: expected shape \(6, 3\)"):
        write_store(tmp_path / "bad.zarr", d)
    d = make_data(rng)
    d.units = "feet"
    with pytest.raises(ValueError, match="units"):
        write_store(tmp_path / "bad.zarr", d)
