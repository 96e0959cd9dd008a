"""Stores through fsspec URLs (file://): the same round trip and refusals as local paths.
S3 / GCS go through the same code with s3fs / gcsfs installed (not tested here: no network)."""

import fsspec
import numpy as np
import pytest
import zarr

from vpdr.io import SequenceData, StoreError, open_store, read_store, write_store
from vpdr.io.store import is_url

FIELDS = ("K", "R", "T", "D", "D_conf", "images", "frame_ids", "masks")


def make_data(rng, N=6, H=12, W=16, masks=True):
    return SequenceData(
        K=np.tile(np.diag([20.0, 21.0, 1.0]), (N, 1, 1)), R=np.tile(np.eye(3), (N, 1, 1)),
        T=rng.normal(size=(N, 3)), D=rng.uniform(1, 2, size=(N, H, W)).astype(np.float32),
        D_conf=rng.uniform(0, 1, size=(N, H, W)).astype(np.float32),
        images=rng.integers(0, 255, size=(N, H, W, 3), dtype=np.uint8), frame_ids=np.arange(N) * 3,
        category="car", sequence="seq000", source="colmap", units="sfm-units",
        quality={"registered_fraction": np.float64(0.95), "n_models": 1},
        masks=rng.uniform(size=(N, H, W)) > 0.5 if masks else None,
    )


def test_file_url_round_trip_is_exact_and_equals_local(tmp_path, rng):
    d = make_data(rng)
    url = f"file://{tmp_path}/nested/dir/s.zarr"  # parents do not exist yet
    assert is_url(url) and not is_url(str(tmp_path))
    assert write_store(url, d) == url
    r = read_store(url)
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(d, name), getattr(r, name), err_msg=name)
    assert r.quality == {"registered_fraction": 0.95, "n_models": 1}
    assert (r.category, r.sequence, r.source, r.units) == ("car", "seq000", "colmap", "sfm-units")
    s = open_store(url)
    assert len(s) == 6 and s.frame(2)["frame_id"] == 6 and s.attrs["complete"] is True
    # The URL store is an ordinary store on disk: the local reader sees the same arrays.
    local = read_store(tmp_path / "nested" / "dir" / "s.zarr")
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(local, name), getattr(r, name), err_msg=name)


def test_url_rewrite_replaces_existing_store(tmp_path, rng):
    url = f"file://{tmp_path}/s.zarr"
    write_store(url, make_data(rng, N=6))
    write_store(url, make_data(rng, N=3, masks=False))
    s = open_store(url)
    assert len(s) == 3 and not s.has_masks


def test_url_store_without_complete_flag_is_refused(tmp_path, rng):
    url = f"file://{tmp_path}/s.zarr"
    write_store(url, make_data(rng))
    # A writer that died before its last step: the `complete` attribute (written last) is absent.
    g = zarr.open_group(url, mode="r+")
    del g.attrs["complete"]
    with pytest.raises(StoreError, match=r"s\.zarr: store is incomplete"):
        open_store(url)


def test_url_store_with_missing_chunk_is_refused(tmp_path, rng):
    url = f"file://{tmp_path}/s.zarr"
    write_store(url, make_data(rng))
    fs, root = fsspec.core.url_to_fs(url)
    chunk = sorted(p for p in fs.find(f"{root}/D") if "/c/" in p)[0]
    fs.rm(chunk)
    with pytest.raises(StoreError, match=r"array 'D' has 5 of 6 chunks"):
        read_store(url)


def test_missing_url_store_is_refused(tmp_path):
    with pytest.raises(StoreError, match="store does not exist"):
        open_store(f"file://{tmp_path}/none.zarr")
