"""train.trunk_lr_scale / freeze_trunk_bn (and the baselines' copies): a frozen trunk leaves every
trunk tensor bitwise unchanged while the heads move; a scaled trunk gets its learning rate; frozen
batch-norm keeps the running statistics."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from vpdr.baselines.train import BaselineConfig, train_vpnet
from vpdr.baselines.vpnet import VPNet
from vpdr.io import open_store
from vpdr.models import ModelConfig, VpDRNet
from vpdr.train import TrainConfig, load_checkpoint, train_stage1
from vpdr.train.loop import make_optimizer, train_mode, trunk_param_groups

TINY = ModelConfig(height=30, width=40, base_width=8, hc_channels=16, vp_channels=(16, 16, 16),
                   depth_channels=(8, 8), pcl_width=32, n_support=64, pcl_points_train=(50, 200),
                   pcl_points_test=150)
SHORT = dict(steps=3, steps_stage2=2, batch_size=2, augment_warmup=0, checkpoint_every=100, monitor_frames=4)


def _initial(cfg: ModelConfig, seed: int = 0) -> dict:
    torch.manual_seed(seed)  # as train_stage1: the same initial weights
    return {k: v.clone() for k, v in VpDRNet(cfg).state_dict().items()}


def _changed(before: dict, after: dict, prefix: str) -> tuple[int, int]:
    keys = [k for k in before if k.startswith(prefix)]
    return sum(not torch.equal(before[k], after[k].to(before[k].dtype)) for k in keys), len(keys)


@pytest.mark.parametrize("freeze_bn", [False, True])
def test_frozen_trunk_stays_bitwise_while_heads_learn(tmp_path, toy_data, freeze_bn):
    store, _ = toy_data
    before = _initial(TINY)
    out = tmp_path / "s1.pt"
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    train_stage1([store], out, TINY, TrainConfig(**SHORT, trunk_lr_scale=0.0, freeze_trunk_bn=freeze_bn), seed=0)
    torch.set_num_threads(threads)
    after = load_checkpoint(out)["model"]
    weights = {k: v for k, v in before.items() if not k.endswith(("running_mean", "running_var",
                                                                   "num_batches_tracked"))}
    n_changed, n = _changed(weights, after, "trunk.")
    assert n > 10 and n_changed == 0  # no trunk weight moved
    stats = {k: v for k, v in before.items() if k.startswith("trunk.") and k.endswith("running_mean")}
    n_stats_changed, n_stats = _changed(stats, after, "trunk.")
    # batch-norm statistics move in train mode (3 steps), stay in frozen mode
    assert (n_stats_changed == 0) if freeze_bn else (n_stats_changed == n_stats > 0)
    n_vp, m = _changed(before, after, "vp.")
    assert n_vp >= m // 2  # the viewpoint head did learn


def test_trunk_learning_rate_is_scaled_and_decays_with_the_rest():
    net = VpDRNet(TINY)
    groups = trunk_param_groups(net, ("pcl.",), 0.1)
    n_trunk = sum(1 for n, _ in net.named_parameters() if n.startswith("trunk."))
    n_rest = sum(1 for n, _ in net.named_parameters() if not n.startswith(("trunk.", "pcl.")))
    assert [len(g["params"]) for g in groups] == [n_trunk, n_rest]
    opt = make_optimizer(groups, TrainConfig(lr=0.01))
    np.testing.assert_allclose([g["lr"] for g in opt.param_groups], [0.001, 0.01], rtol=1e-12)
    # the plateau rule lowers both tenfold, keeping the ratio
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, factor=0.1, patience=0)
    sched.step(1.0)
    sched.step(2.0)
    np.testing.assert_allclose([g["lr"] for g in opt.param_groups], [1e-4, 1e-3], rtol=1e-12)
    with pytest.raises(ValueError, match="train.trunk_lr_scale"):
        TrainConfig(trunk_lr_scale=-1.0).validate()


def test_frozen_batch_norm_keeps_running_statistics():
    net = VpDRNet(TINY)
    before = {k: v.clone() for k, v in net.state_dict().items() if "running_mean" in k}
    train_mode(net, freeze_trunk_bn=True)
    assert net.training and not any(m.training for m in net.trunk.modules()
                                    if isinstance(m, torch.nn.BatchNorm2d))
    net(torch.rand(2, 3, 30, 40))
    after = net.state_dict()
    assert all(torch.equal(v, after[k]) for k, v in before.items() if k.startswith("trunk."))
    head_bn = [k for k in before if not k.startswith("trunk.")]
    assert head_bn and any(not torch.equal(before[k], after[k]) for k in head_bn)  # heads still adapt


@pytest.mark.parametrize(("head", "angles"), [("linear", "camera"), ("phi_vp", "viewpoint")])
def test_vpnet_frozen_trunk(tmp_path, toy_data, head, angles):
    from vpdr.evaluate.run import load_vpnet

    store, _ = toy_data
    P = open_store(store).poses()
    out = tmp_path / "vpnet.pt"
    cfg = dataclasses.replace(BaselineConfig(steps=3, batch_size=4), trunk_lr_scale=0.0, vpnet_head=head,
                              vpnet_angles=angles)
    torch.manual_seed(0)  # as train_vpnet: the same initial weights
    before = {k: v.clone() for k, v in VPNet(TINY, n_bins=cfg.n_bins, head=head).state_dict().items()}
    train_vpnet([store], [(P["R"], P["T"])], out, TINY, cfg, seed=0)
    after = load_checkpoint(out)["model"]
    weights = {k: v for k, v in before.items() if "running" not in k and "num_batches" not in k}
    n_changed, n = _changed(weights, after, "trunk.")
    assert n > 10 and n_changed == 0
    for prefix in ("head.",) + (("hypercolumn.", "blocks.") if head == "phi_vp" else ()):
        n_head, m = _changed(weights, after, prefix)
        assert m > 0 and n_head >= m // 2, prefix  # every trained layer moved
    net = load_vpnet(out)  # the checkpoint says which head to build
    assert net.head_type == head and set(net.state_dict()) == set(after)
    if angles == "camera":
        assert net.frame is None
    else:  # the toy store's own cameras' level camera
        from vpdr.geometry import level_camera

        np.testing.assert_allclose(net.frame, level_camera(P["R"]), atol=1e-12)


def test_vpnet_viewpoint_angles_without_a_common_up_fall_back_to_camera_angles(tmp_path, toy_data, caplog):
    """Poses whose cameras' up directions cancel (every other frame upside down, as an alignment that
    turned one video over) cannot be levelled: VPNet warns and trains on the camera angles, and the
    checkpoint says so (vpnet_frame: None), instead of failing the rule."""
    import logging

    from vpdr.evaluate.run import load_vpnet
    from vpdr.geometry import level_camera

    store, _ = toy_data
    P = open_store(store).poses()
    R = P["R"].copy()
    n = len(R) - len(R) % 2  # an even number of frames, half of them turned over
    R[1:n:2] = np.diag([-1.0, -1.0, 1.0]) @ R[1:n:2]  # 180 deg about the optical axis: -y flips
    with pytest.raises(ValueError, match="share no up"):
        level_camera(R[:n])
    cfg = BaselineConfig(steps=3, batch_size=4, vpnet_head="phi_vp", vpnet_angles="viewpoint")
    out = tmp_path / "vpnet.pt"
    with caplog.at_level(logging.WARNING):
        train_vpnet([store], [(R[:n], P["T"][:n])], out, TINY, cfg, seed=0)
    assert any("camera Euler angles instead" in r.getMessage() for r in caplog.records)
    ck = load_checkpoint(out)
    assert ck["vpnet_frame"] is None
    assert load_vpnet(out).frame is None  # evaluation reads the same angles back
