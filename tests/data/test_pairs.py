import json

import cv2
import numpy as np
import pytest
import torch

from vpdr.data import DataConfig, PairBatches, list_usable_stores
from vpdr.io import SequenceData, open_store, write_store


def make_store(path, rng, N=7, H=24, W=32, units="metres", R=None):
    R = np.tile(np.eye(3), (N, 1, 1)) if R is None else R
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


def test_first_sequences_curriculum_draws_from_the_first_stores_then_all(tmp_path, rng):
    """Steps before first_sequences_steps draw only stores [0, first_sequences); from that step on
    the batches are those of a loader without the curriculum (a pure function of seed and step)."""
    stores = [make_store(tmp_path / f"s{i}.zarr", rng, N=3, H=8, W=8) for i in range(5)]
    base = dict(height=4, width=4, batch_size=40)
    plain = PairBatches(stores, DataConfig(**base), seed=1, n_steps=20)
    cur = PairBatches(stores, DataConfig(**base, first_sequences=2, first_sequences_steps=10), seed=1, n_steps=20)
    early = {si for step in range(10) for si, _, _ in cur.draw_pairs(step)}
    assert early == {0, 1}
    assert len({si for step in range(10) for si, _, _ in plain.draw_pairs(step)}) == 5
    for step in (10, 11, 19):
        assert cur.draw_pairs(step) == plain.draw_pairs(step)
    late = {si for step in range(10, 20) for si, _, _ in cur.draw_pairs(step)}
    assert late == set(range(5))
    with pytest.raises(ValueError, match="first_sequences"):
        DataConfig(**base, first_sequences=-1).validate()


def test_far_pairs_draw_views_far_apart_and_leave_the_other_pairs(tmp_path, rng):
    """With far_pairs p, about a share p of the pairs are redrawn among the frames at least far_pair_deg
    from t (by the store's own rotations); the rest, and every pair of a loader without it, are the
    plain draws."""
    from scipy.spatial.transform import Rotation

    walk = Rotation.from_euler("z", np.arange(30)[:, None] * 12.0, degrees=True).as_matrix()  # a walk-around
    path = make_store(tmp_path / "s.zarr", rng, N=30, H=8, W=8, R=walk)
    base = dict(height=4, width=4, batch_size=200)
    plain = PairBatches([path], DataConfig(**base), seed=2, n_steps=1)
    far = PairBatches([path], DataConfig(**base, far_pairs=0.5, far_pair_deg=120.0), seed=2, n_steps=1)
    angle = plain.relative_angles(0)
    assert np.isclose(angle[0, 15], 180.0) and np.isclose(angle[3, 1], 24.0) and np.allclose(angle, angle.T)
    a_plain = np.array([angle[t, u] for _, t, u in plain.draw_pairs(0)])
    a_far = np.array([angle[t, u] for _, t, u in far.draw_pairs(0)])
    # 11 of the other 29 frames are >= 120 deg away: a share 0.38 of plain draws, 0.5 + 0.5 * 0.38 with p 0.5
    assert 0.28 < np.mean(a_plain >= 120) < 0.48 and 0.6 < np.mean(a_far >= 120) < 0.8
    kept = a_far < 120
    assert [p[:2] for p in far.draw_pairs(0)] == [p[:2] for p in plain.draw_pairs(0)]
    assert np.array_equal(a_far[kept & (a_plain < 120)], a_plain[kept & (a_plain < 120)])
    assert PairBatches([path], DataConfig(**base, far_pair_deg=120.0), seed=2, n_steps=1).draw_pairs(0) \
        == plain.draw_pairs(0)
    for bad in (dict(far_pairs=1.5), dict(far_pair_deg=200.0)):
        with pytest.raises(ValueError, match="far_pair"):
            DataConfig(**base, **bad).validate()


def test_quality_gate_filters_stores(tmp_path, rng):
    a, b = make_store(tmp_path / "a.zarr", rng), make_store(tmp_path / "b.zarr", rng)
    qa, qb = tmp_path / "a.json", tmp_path / "b.json"
    qa.write_text(json.dumps({"status": "ok"}))
    qb.write_text(json.dumps({"status": "excluded", "reason": "few frames"}))
    assert list_usable_stores([a, b], [qa, qb]) == [a]
    with pytest.raises(ValueError, match="no usable stores"):
        PairBatches([], DataConfig(), seed=0, n_steps=1)


# --- object-centred views and background replacement (DataConfig.object_crop, background_*) -------

CROP = dict(height=48, width=64, batch_size=6, object_crop=True)


def test_object_crop_off_is_unchanged_by_clouds(object_data):
    stores, clouds = object_data
    a = PairBatches(stores, DataConfig(height=12, width=16, batch_size=4), seed=1, n_steps=3)[2]
    b = PairBatches(stores, DataConfig(height=12, width=16, batch_size=4), seed=1, n_steps=3, clouds=clouds)[2]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_object_crop_batches_are_reproducible_and_centred_on_the_object(object_data):
    stores, clouds = object_data
    cfg = DataConfig(**CROP)
    ds = PairBatches(stores, cfg, seed=4, n_steps=10, clouds=clouds)
    b = ds[3]
    assert b["image"].shape == (6, 2, 3, 48, 64) and b["depth"].shape == (6, 2, 48, 64)
    b2 = PairBatches(stores, cfg, seed=4, n_steps=10, clouds=clouds)[3]  # a fresh copy (no cache)
    cold = PairBatches(stores, DataConfig(**CROP, cache_mb=0), seed=4, n_steps=10, clouds=clouds)[3]
    for k in b:
        assert torch.equal(b[k], b2[k]) and torch.equal(b[k], cold[k]), k
    assert not torch.equal(ds[4]["image"], b["image"])
    # the true object, projected with the batch's K and pose, fills the crop as the test crops do:
    # its box is 1 / margin of the crop (up to the jitter and the fused cloud's own error)
    for i in range(6):
        for j in range(2):
            st = open_store(stores[int(b["seq"][i])])
            m = st["masks"][int(b["frame"][i, j])]
            K0 = st["K"][int(b["frame"][i, j])]
            vs, us = np.nonzero(m)
            X = np.stack([us, vs, np.ones_like(us)], 1) @ np.linalg.inv(K0).T  # rays of the mask pixels
            uv = X @ b["K"][i, j].double().numpy().T
            uv = uv[:, :2] / uv[:, 2:]
            w = (np.percentile(uv[:, 0], 99.5) - np.percentile(uv[:, 0], 0.5)) / 64
            h = (np.percentile(uv[:, 1], 99.5) - np.percentile(uv[:, 1], 0.5)) / 48
            assert 0.75 < max(w, h) < 1.15, (i, j, w, h)  # measured 0.84-1.08 (1 / 1.1 nominal, jitter 10%)
            centre = np.median(uv, 0) / [64, 48]
            assert np.all(np.abs(centre - 0.5) < 0.15), centre  # measured within 0.1


def test_object_crop_depth_follows_the_crop(object_data, object_stores):
    """Object pixels of the crop (the true mask, cut by the same crop) back-project, with their depth,
    the crop's K and the frame's unchanged pose, onto the object's true surface."""
    from vpdr.data.crops import ObjectCloud, crop_frame, training_crop_box
    from vpdr.geometry import depth_to_points, invert_pose, transform_points
    from vpdr.reconstruct.fuse import read_ply

    stores, clouds = object_data
    cfg = DataConfig(**CROP)
    ds = PairBatches(stores, cfg, seed=0, n_steps=1, clouds=clouds)
    obj = ObjectCloud.from_points(read_ply(object_stores["car"]["gt_cloud"]))
    st = open_store(stores[0])
    for f in (1, 4, 8):
        x = ds.frame_input(0, f, np.random.default_rng(f))
        box = training_crop_box(ds.object_boxes(0)[f], cfg.crop_margin, 0.75, np.random.default_rng(f),
                                cfg.crop_scale_jitter, cfg.crop_centre_jitter)
        true = crop_frame(st["images"][f], st["K"][f], box, (48, 64), mask=st["masks"][f])["mask"]
        on = true & (x["conf"].numpy() > 0)
        assert on.mean() > 0.3
        X = depth_to_points(x["depth"].double(), x["K"].double())[torch.from_numpy(on)]
        d, _ = obj.tree.query(transform_points(*invert_pose(x["R"].double(), x["T"].double()), X).numpy())
        # 4000 surface samples: their spacing, not the crop, sets these distances
        assert np.median(d) < 0.02 * obj.size and np.percentile(d, 95) < 0.04 * obj.size


def test_background_replacement_keeps_the_object_bitwise(object_data):
    stores, clouds = object_data
    plain = PairBatches(stores, DataConfig(**CROP, background_flat=1e-9), seed=0, n_steps=1, clouds=clouds)
    for kind, kw in (("flat", dict(background_flat=1.0)), ("texture", dict(background_texture=1.0)),
                     ("other", dict(background_other=1.0))):
        ds = PairBatches(stores, DataConfig(**CROP, **kw), seed=0, n_steps=1, clouds=clouds)
        for i, f in ((0, 2), (1, 7)):
            a = plain.frame_arrays(i, f, np.random.default_rng([9, i, f]))
            b = ds.frame_arrays(i, f, np.random.default_rng([9, i, f]))
            assert a["background"] is None and b["background"] is not None  # same crop draws, then bg
            m = b["mask"]
            np.testing.assert_array_equal(b["image"][m], a["image"][m])  # object pixels untouched
            np.testing.assert_array_equal(b["image"][~m], b["background"][~m])
            assert (b["conf"][~m] == 0).all() and np.array_equal(b["conf"][m], a["conf"][m])
            np.testing.assert_array_equal(b["depth"], a["depth"])  # kept for the warp (conf 0 = no label)
            if kind == "flat":
                assert len(np.unique(b["image"][~m], axis=0)) == 1
            if kind == "other":  # a whole frame of the other sequence, its own object painted out
                st = open_store(stores[1 - i])
                frames = [cv2.resize(im, (64, 48), interpolation=cv2.INTER_AREA) for im in st["images"][...]]
                same = [(b["background"] == fr).all(-1) for fr in frames]
                g = int(np.argmax([s.mean() for s in same]))
                true = cv2.resize(st["masks"][g].astype(np.uint8), (64, 48), interpolation=cv2.INTER_NEAREST) > 0
                assert same[g].mean() > 0.5 and true.any()  # the scene kept where its object is not
                assert (true & same[g]).sum() <= 0.05 * true.sum()  # its object gone (measured 0-0.8% left)
                assert (~same[g]).sum() < 3 * true.sum()  # and not much more (measured 1.4-1.5x)
    # and the batches: the object mask is applied to the whole pair dimension
    ds = PairBatches(stores, DataConfig(**CROP, background_flat=1.0), seed=0, n_steps=1, clouds=clouds)
    assert (ds[0]["conf"] == 0).float().mean() > 0.2


def test_object_mask_of_the_loader_matches_the_true_mask(object_data):
    """The mask the loader composites with, against the true mask cut by the same crop."""
    from vpdr.data.crops import crop_frame, training_crop_box

    stores, clouds = object_data
    cfg = DataConfig(**CROP, background_texture=1.0)
    ds = PairBatches(stores, cfg, seed=0, n_steps=1, clouds=clouds)
    iou = []
    for i in range(2):
        st = open_store(stores[i])
        for f in range(0, 10, 3):
            x = ds.frame_arrays(i, f, np.random.default_rng(f))
            box = training_crop_box(ds.object_boxes(i)[f], cfg.crop_margin, 0.75, np.random.default_rng(f),
                                    cfg.crop_scale_jitter, cfg.crop_centre_jitter)
            true = crop_frame(st["images"][f], st["K"][f], box, (48, 64), mask=st["masks"][f])["mask"]
            iou.append((x["mask"] & true).sum() / (x["mask"] | true).sum())
    assert np.median(iou) > 0.8, iou  # measured 0.87 (0.83-0.93) with the fused clouds


def test_object_crop_needs_clouds_and_valid_settings(object_data):
    stores, clouds = object_data
    with pytest.raises(ValueError, match="fused clouds"):
        PairBatches(stores, DataConfig(**CROP), seed=0, n_steps=1)
    with pytest.raises(ValueError, match="one per store"):
        PairBatches(stores, DataConfig(**CROP), seed=0, n_steps=1, clouds=clouds[:1])
    with pytest.raises(ValueError, match="background_"):
        PairBatches(stores, DataConfig(background_flat=0.6, background_texture=0.6), seed=0, n_steps=1,
                    clouds=clouds)
    with pytest.raises(ValueError, match="crop_margin"):
        PairBatches(stores, DataConfig(**CROP, crop_margin=0.9), seed=0, n_steps=1, clouds=clouds)


def test_object_crop_cache_stays_bounded(object_data):
    stores, clouds = object_data
    cfg = DataConfig(**{**CROP, "cache_mb": 1.0}, background_other=0.5)
    ds = PairBatches(stores, cfg, seed=0, n_steps=20, clouds=clouds)
    for step in range(8):
        ds[step]
        assert 0 < ds._cache_bytes <= 2**20
        assert ds._cache_bytes == sum(sum(v.nbytes for v in e.values()) for e in ds._cache.values())
    assert any(k[0] == "background" for k in ds._cache)  # other sequences' frames share the cache
