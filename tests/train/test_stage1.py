"""Stage 1 on one toy sequence: the viewpoint is learnt (e_R^rel), the depth NLL falls, and the
trained network's poses and depth agree with the sequence's ground truth."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vpdr.io import open_store
from vpdr.losses import depth_nll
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
    assert ck["train_winding"] == {"car/seq000": 1}  # its answers go round once with the camera


def _depth_nll_on_store(model, store, lam) -> tuple[float, float]:
    """Depth NLL and median |d_hat / (lambda d) - 1| over every 3rd frame of the (60x80) store."""
    st = open_store(store)
    fr = [st.frame(i) for i in range(0, len(st), 3)]
    x = torch.stack([torch.from_numpy(f["image"]).permute(2, 0, 1).float() / 255 for f in fr])
    D = torch.from_numpy(np.stack([f["D"] for f in fr]))
    model.eval()
    with torch.no_grad():
        out = model(x)
    nll = depth_nll(out["depth"], out["sigma_depth"], D, (D > 0).float(), scale=lam)["loss_D"]
    ok = D > 0
    rel = (out["depth"][ok] / (lam * D[ok]) - 1).abs().median()
    return float(nll), float(rel)


def test_depth_nll_decreases(trained):
    """At the scale lambda the tracker settled on, the trained network's depth NLL on the sequence is
    far below the untrained one's, and its depth is lambda x the sequence's to a few percent."""
    model, ck = load_model(trained["stage1"])
    lam = float(np.exp(ck["scale"]["scales"]["car/seq000"][0]))
    torch.manual_seed(0)
    nll0, rel0 = _depth_nll_on_store(VpDRNet(trained["model_cfg"]), trained["store"], lam)
    nll, rel = _depth_nll_on_store(model, trained["store"], lam)
    assert nll < nll0 - 3.0, (nll0, nll)
    assert rel0 > 0.5 and rel < 0.15, (rel0, rel)
    # the training log agrees: relative depth error of the last 25 steps vs the first 25
    log = read_loss_csv(trained["log1"])
    assert np.mean(log["depth_abs_rel"][-5:]) < 0.3 * np.mean(log["depth_abs_rel"][:5])


def test_relative_translation_direction_is_learnt(trained):
    from vpdr.metrics.pose import relative_pose_errors
    from vpdr.train import predict_store_poses

    model, _ = load_model(trained["stage1"])
    p = predict_store_poses(model, trained["store"])
    _, e_T = relative_pose_errors(p["R"], p["T"], p["R_hat"], p["T_hat"])
    # l2-normalized relative translations: 0 = same direction, sqrt(2) = orthogonal, 2 = opposite
    assert np.median(e_T) < 0.2
