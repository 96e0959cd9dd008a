"""Stage 1 on one toy sequence: the viewpoint is learnt (e_R^rel), the depth NLL falls, and the
trained network's poses and depth agree with the sequence's ground truth."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vpdr.io import open_store
from vpdr.models import ModelConfig, VpDRNet
from vpdr.train import load_model, relative_rotation_errors
from vpdr.train.loop import read_loss_csv


def test_untrained_network_is_far_from_the_relative_rotations(toy_data):
    store, _ = toy_data
    torch.manual_seed(0)
    e = relative_rotation_errors(VpDRNet(ModelConfig(depth_channels=(16, 8))), store)
    assert np.median(e) > 60.0


def test_training_drives_relative_rotation_error_below_10_degrees(trained):
    model, ck = load_model(trained["stage1"])
    e = relative_rotation_errors(model, trained["store"])  # all 276 pairs of the 24 frames, eval mode
    assert np.median(e) < 10.0, f"median e_R^rel {np.median(e):.1f} deg"
    # the checkpoint's own record of the same number
    assert ck["train_e_R_rel_deg"]["car/seq000"] == pytest.approx(float(np.median(e)), abs=1e-6)


def test_depth_nll_decreases_and_depth_follows_the_sequence_scale(trained):
    log = read_loss_csv(trained["log1"])
    d = log["loss_D"]
    first, last = np.mean(d[:5]), np.mean(d[-5:])  # rows every 5 steps: steps 0-20 vs the last 25
    assert last < first - 1.0, f"depth NLL {first:.2f} -> {last:.2f}"
    assert np.mean(log["depth_abs_rel"][-5:]) < 0.5 * np.mean(log["depth_abs_rel"][:5])
    # predicted depth / GT depth is the sequence scale lambda the tracker learnt (SfM-like store)
    model, ck = load_model(trained["stage1"])
    st = open_store(trained["store"])
    lam = np.exp(ck["scale"]["scales"]["car/seq000"][0])
    fr = [st.frame(i) for i in range(0, len(st), 4)]
    x = torch.stack([torch.from_numpy(f["image"]).permute(2, 0, 1).float() / 255 for f in fr])
    with torch.no_grad():
        d_hat = model(x)["depth"].numpy()
    D = np.stack([f["D"] for f in fr])
    ok = D > 0
    ratio = np.median(d_hat[ok] / D[ok])
    assert ratio == pytest.approx(lam, rel=0.25)
    assert np.median(np.abs(d_hat[ok] / (lam * D[ok]) - 1)) < 0.25


def test_relative_translation_direction_is_learnt(trained):
    from vpdr.metrics.pose import relative_pose_errors
    from vpdr.train import predict_store_poses

    model, _ = load_model(trained["stage1"])
    p = predict_store_poses(model, trained["store"])
    _, e_T = relative_pose_errors(p["R"], p["T"], p["R_hat"], p["T_hat"])
    # l2-normalized relative translations: 0 = same direction, sqrt(2) = orthogonal, 2 = opposite
    assert np.median(e_T) < 0.35
