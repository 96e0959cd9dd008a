"""Oracle stores: the ground truth in a random gauge that the stored (h, lambda) undo exactly."""

from __future__ import annotations

import numpy as np
import pytest

from vpdr.geometry import relative_pose
from vpdr.io import read_store
from vpdr.io import sequence as seqio
from vpdr.synth import canonical_to_store, write_oracle_store


@pytest.mark.parametrize("cat, modality", [("car", "rgb"), ("chair", "rgbd")])
def test_undoing_the_gauge_recovers_gt(tmp_path, sequences, cat, modality):
    seq, gt, meta = sequences[cat]
    path = write_oracle_store(
        seq, gt, tmp_path / "s.zarr", category=cat, sequence="seq000", modality=modality, seed=3
    )
    d = read_store(path)
    cams = seqio.read_cameras(gt / seqio.CAMERAS)
    fr = seqio.read_gt_frames(gt / seqio.FRAMES)
    g = d.quality["oracle_gauge"]
    R_h, t_h, lam = np.array(g["R_h"]), np.array(g["t_h"]), g["lambda"]
    assert d.source == "ground-truth" and d.category == cat and d.sequence == "seq000"
    if modality == "rgb":
        assert d.units == "sfm-units" and not d.metric_scale and 0.2 <= lam <= 5.0 and lam != 1.0
    else:
        assert d.units == "metres" and d.metric_scale and lam == 1.0
    # the gauge is a real change of frame ...
    assert np.abs(d.R - cams["R"]).max() > 0.1
    # ... that the stored h, lambda undo
    R = d.R @ R_h.T
    T = d.T / lam - (R @ t_h[:, None])[..., 0]
    np.testing.assert_allclose(R, cams["R"], atol=1e-9)
    np.testing.assert_allclose(T, cams["T"], atol=1e-9)
    np.testing.assert_allclose(d.D / lam, fr["depth"], rtol=1e-6)
    # canonical points in the store's frame: the store's cameras see them at lambda x the GT depth
    x = np.random.default_rng(0).normal(0.0, 0.5, (20, 3))
    y = canonical_to_store(x, g)
    np.testing.assert_allclose(y @ d.R[1].T + d.T[1], lam * (x @ cams["R"][1].T + cams["T"][1]), atol=1e-9)
    np.testing.assert_array_equal(d.D_conf, (fr["depth"] > 0).astype(np.float32))
    np.testing.assert_array_equal(d.masks, fr["mask"])
    np.testing.assert_array_equal(d.images[1], seqio.read_rgb(seq / seqio.RGB_DIR / seqio.frame_name(1)))
    np.testing.assert_allclose(d.K, cams["K"])
    # relative rotations are gauge-free; relative translations scale by lambda
    Ru, Tu = relative_pose(d.R[0], d.T[0], d.R[3], d.T[3])
    Rg, Tg = relative_pose(cams["R"][0], cams["T"][0], cams["R"][3], cams["T"][3])
    np.testing.assert_allclose(Ru, Rg, atol=1e-9)
    np.testing.assert_allclose(Tu, lam * Tg, atol=1e-9)


def test_gauge_differs_per_sequence_and_is_deterministic(tmp_path, sequences):
    seq, gt, _ = sequences["car"]
    a = read_store(write_oracle_store(seq, gt, tmp_path / "a.zarr", "car", "seq000", "rgb", 3))
    b = read_store(write_oracle_store(seq, gt, tmp_path / "b.zarr", "car", "seq000", "rgb", 3))
    c = read_store(write_oracle_store(seq, gt, tmp_path / "c.zarr", "car", "seq001", "rgb", 3))
    np.testing.assert_array_equal(a.R, b.R)
    assert a.quality["oracle_gauge"] == b.quality["oracle_gauge"]
    assert not np.allclose(a.R, c.R)


def test_bad_modality_is_named(tmp_path, sequences):
    seq, gt, _ = sequences["car"]
    with pytest.raises(ValueError, match="modality: expected one of"):
        write_oracle_store(seq, gt, tmp_path / "a.zarr", "car", "seq000", "stereo", 0)
