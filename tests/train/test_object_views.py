"""Training on object-centred views (train.object_crop): the checkpoint records the views, K_train is
the crops' K, stage 2 refuses a stage 1 of other views, and the baselines' frames are the same crops."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vpdr.baselines.train import FrameBatches
from vpdr.data import PairBatches
from vpdr.io import open_store
from vpdr.models import ModelConfig
from vpdr.train import TrainConfig, load_checkpoint, train_stage1, train_stage2
from vpdr.train.stage1 import data_config

TINY = ModelConfig(height=30, width=40, base_width=8, hc_channels=16, vp_channels=(16, 16, 16),
                   depth_channels=(8, 8), pcl_width=32, n_support=64, pcl_points_train=(50, 200),
                   pcl_points_test=150)
SHORT = dict(steps=3, steps_stage2=2, batch_size=2, augment_warmup=0, checkpoint_every=100, gt_points=128,
             monitor_frames=4)


@pytest.fixture(scope="module")
def cropped_stage1(tmp_path_factory, toy_data):
    store, cloud = toy_data
    out = tmp_path_factory.mktemp("views") / "stage1.pt"
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    train_stage1([store], out, TINY, TrainConfig(**SHORT, object_crop=True), seed=0, clouds=[cloud])
    torch.set_num_threads(threads)
    return out


def test_checkpoint_records_the_views_and_the_crops_K(cropped_stage1, toy_data):
    store, cloud = toy_data
    ck = load_checkpoint(cropped_stage1)
    assert ck["input"] == {"object_crop": True, "crop_margin": 1.1}
    data = PairBatches([store], data_config(TINY, TrainConfig(**SHORT, object_crop=True)), 0, 1, clouds=[cloud])
    Ks = np.stack([data.frame_arrays(0, f)["K"] for f in range(data.n_frames[0])])
    K_train = np.asarray(ck["K_train"])
    # the median centred crop's K: its focal follows the object's size, not the whole frame's 60x80
    np.testing.assert_allclose(K_train, np.median(Ks[np.linspace(0, 23, 16).round().astype(int)], 0), rtol=1e-6)
    assert K_train[0, 0] > 40 / 80 * open_store(store)["K"][0][0, 0]  # the whole frame's focal at 30x40


def test_stage2_refuses_a_stage1_of_other_views(cropped_stage1, toy_data, tmp_path):
    store, cloud = toy_data
    with pytest.raises(ValueError, match="object_crop"):
        train_stage2([store], [cloud], cropped_stage1, tmp_path / "s2.pt", TrainConfig(**SHORT), seed=0)


def test_baseline_frames_are_the_training_views(toy_data):
    store, cloud = toy_data
    plain = FrameBatches([store], None, 30, 40, 4, seed=2, n_steps=3)
    same = FrameBatches([store], None, 30, 40, 4, seed=2, n_steps=3, views=data_config(TINY, TrainConfig()),
                        clouds=[cloud])
    a, b = plain[1], same[1]
    assert all(torch.equal(a[k], b[k]) for k in a)  # whole-frame views: unchanged
    views = data_config(TINY, TrainConfig(object_crop=True))
    crop = FrameBatches([store], None, 30, 40, 4, seed=2, n_steps=3, views=views, clouds=[cloud])
    c = crop[1]
    # the object fills the crop: a longer focal than the whole frame's (the toy car spans most of it)
    assert c["image"].shape == a["image"].shape and (c["K"][:, 0, 0] > a["K"][:, 0, 0]).all()
    again = FrameBatches([store], None, 30, 40, 4, seed=2, n_steps=3, views=views, clouds=[cloud])[1]
    assert all(torch.equal(c[k], again[k]) for k in c)
