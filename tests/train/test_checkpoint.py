"""Checkpoints load with torch.load(weights_only=True); a checkpoint of another config is refused by name."""

from __future__ import annotations

import pytest
import torch

from vpdr.augment import AugmentConfig
from vpdr.evaluate.run import sigmas_trained
from vpdr.models import ModelConfig, VpDRNet
from vpdr.train import CheckpointError, load_checkpoint, load_model, save_checkpoint, train_stage1
from vpdr.train.config import TrainConfig


def test_trained_checkpoints_load_weights_only(trained):
    for key in ("stage1", "stage2"):
        ck = torch.load(trained[key], map_location="cpu", weights_only=True)
        assert ck["format"] == "vpdr-checkpoint-1" and ck["stage"] == int(key[-1])
        assert ck["model_config"] == trained["model_cfg"].to_dict()
        assert ck["step"] == (trained["cfg"].steps if key == "stage1" else trained["cfg"].steps_stage2)
        assert "car/seq000" in ck["scale"]["scales"]
        assert ck["prob"] is True  # stage 2 keeps what stage 1 was trained with
        net = VpDRNet(ModelConfig.from_dict(ck["model_config"]))
        net.load_state_dict(ck["model"])  # strict: every tensor present and shaped right
        assert sorted(ck) == sorted(load_checkpoint(trained[key]))
    # no resume file is left once a stage has finished
    assert not list(trained["dir"].glob("*.resume.pt"))


def test_noprob_checkpoint_says_its_sigmas_were_not_trained(toy_data, tmp_path):
    # the bench ranks a NoProb network's answers by random scores (as the paper), not by its sigma
    # heads, which no loss reached; it can only tell from the checkpoint
    store, _ = toy_data
    small = ModelConfig(height=30, width=40, base_width=8, hc_channels=16, vp_channels=(16, 16, 16),
                        depth_channels=(8, 8), pcl_branch=False)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        out = train_stage1([store], tmp_path / "noprob.pt", small,
                           TrainConfig(steps=3, batch_size=2, log_every=1, prob=False), AugmentConfig(), seed=0)
    finally:
        torch.set_num_threads(threads)
    ck = load_checkpoint(out)
    assert ck["prob"] is False and ck["step"] == 3
    assert not sigmas_trained(ck)
    assert sigmas_trained({**ck, "prob": True}) and sigmas_trained({k: v for k, v in ck.items() if k != "prob"})


def test_checkpoint_of_another_config_is_refused_by_name(trained):
    model, _ = load_model(trained["stage2"], expect=trained["model_cfg"])
    assert model.config == trained["model_cfg"] and not model.training
    other = ModelConfig(**{**trained["model_cfg"].to_dict(), "base_width": 8, "n_support": 256})
    with pytest.raises(CheckpointError, match=r"stage2\.pt: checkpoint of another model config") as e:
        load_model(trained["stage2"], expect=other)
    assert "base_width: 16 vs expected 8" in str(e.value) and "n_support: 512 vs expected 256" in str(e.value)


def test_foreign_and_damaged_files_are_refused_by_name(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.pt: checkpoint not found"):
        load_model(tmp_path / "missing.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="junk.pt: not a readable vpdr checkpoint"):
        load_model(junk)
    plain = tmp_path / "plain.pt"
    torch.save({"weights": torch.zeros(3)}, plain)
    with pytest.raises(CheckpointError, match="plain.pt: not a vpdr checkpoint"):
        load_model(plain)
    # a config whose network does not fit the stored weights
    cfg = ModelConfig(height=30, width=40, base_width=8, hc_channels=16, vp_channels=(16, 16, 16),
                      depth_channels=(8,), n_support=32)
    bad = tmp_path / "bad.pt"
    save_checkpoint(bad, VpDRNet(cfg), ModelConfig(**{**cfg.to_dict(), "hc_channels": 32}), 0, {"stage": 1})
    with pytest.raises(CheckpointError, match="bad.pt: its weights do not match its model config"):
        load_model(bad)
    vpnet = tmp_path / "vpnet.pt"
    save_checkpoint(vpnet, VpDRNet(cfg), cfg, 0, {"stage": "vpnet"})
    with pytest.raises(CheckpointError, match="vpnet.pt: a VPNet baseline checkpoint"):
        load_model(vpnet)


def test_train_config_checks_values_by_name():
    with pytest.raises(ValueError, match="train.optimizer"):
        TrainConfig(optimizer="rmsprop")
    with pytest.raises(ValueError, match="train.optimizer_stage2"):
        TrainConfig(optimizer_stage2="lbfgs")
    with pytest.raises(ValueError, match="train.decay_last"):
        TrainConfig(decay_last=1.0)
    with pytest.raises(ValueError, match="train.steps_stage2"):
        TrainConfig(steps_stage2=0)
    c = TrainConfig(optimizer="sgd", lr=0.01, optimizer_stage2="adam", lr_stage2=1e-3).for_stage2()
    assert (c.optimizer, c.lr) == ("adam", 1e-3)
    p = TrainConfig.paper()
    assert (p.optimizer, p.lr, p.weight_decay, p.decay_last) == ("sgd", 0.01, 0.0005, 0.0)
