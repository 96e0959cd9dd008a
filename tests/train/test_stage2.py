"""Stage 2 on the toy sequence: l_pcl falls and the completed cloud beats the average cloud it
started from, measured against the GT cloud in the network's global frame."""

from __future__ import annotations

import numpy as np
import torch

from vpdr.io import open_store
from vpdr.losses import ScaleTracker, completed_cloud, nearest_index, sequence_to_global
from vpdr.train import average_category_cloud, load_model, read_cloud
from vpdr.train.loop import read_loss_csv


def _mean_nn(a: torch.Tensor, b: torch.Tensor) -> float:
    """Mean distance from each point of a (n, 3) to its nearest point of b (m, 3)."""
    i = nearest_index(a[None], b[None])[0]
    return float(torch.linalg.vector_norm(a - b[i], dim=-1).mean())


def chamfer(a, b) -> float:
    return _mean_nn(a, b) + _mean_nn(b, a)


def test_pcl_loss_decreases(trained):
    log = read_loss_csv(trained["log2"])
    first, last = np.mean(log["l_pcl"][:3]), np.mean(log["l_pcl"][-3:])
    assert last < 0.8 * first, f"l_pcl {first:.3f} -> {last:.3f}"


def test_completed_cloud_is_closer_to_gt_than_the_initial_average_cloud(trained):
    model1, ck1 = load_model(trained["stage1"])
    model2, ck2 = load_model(trained["stage2"])
    assert ck2["stage"] == 2 and ck2["scale"] == ck1["scale"] and ck2["K_train"] == ck1["K_train"]
    # stage 2 changed nothing but Phi_pcl
    s1, s2 = model1.state_dict(), model2.state_dict()
    assert all(torch.equal(s1[k], s2[k]) for k in s1 if not k.startswith("pcl."))
    assert not torch.equal(s1["pcl.support.bias"], s2["pcl.support.bias"])
    scale = ScaleTracker()
    scale.load_state_dict(ck1["scale"])
    gt = read_cloud(trained["cloud"])
    store = trained["store"]
    M = model2.config.n_support
    init = average_category_cloud(model1, [store], [gt], scale, ["car/seq000"], M, seed=0)
    st = open_store(store)
    lam = scale.get(["car/seq000"])
    d_init, d_done, sizes = [], [], []
    g = torch.Generator().manual_seed(0)
    for f in range(0, len(st), 4):
        fr = st.frame(f)
        x = torch.from_numpy(fr["image"]).permute(2, 0, 1).float()[None] / 255
        with torch.no_grad():
            out = model2(x, K=torch.from_numpy(fr["K"]).float()[None], generator=g)
        R, T = torch.from_numpy(fr["R"]).float()[None], torch.from_numpy(fr["T"]).float()[None]
        C = sequence_to_global(torch.from_numpy(gt[::4]).float()[None], R, T, out["R"], out["T"], lam)[0]
        done = completed_cloud(out["S"][0], out["delta"][0], 0.5 / M)[0]
        sizes.append(len(done))
        d_init.append(chamfer(init, C))
        d_done.append(chamfer(done, C))
    d_init, d_done = np.array(d_init), np.array(d_done)
    assert min(sizes) > 0.1 * M
    assert np.median(d_done) < 0.8 * np.median(d_init), (np.median(d_init), np.median(d_done))
    assert (d_done < d_init).mean() >= 0.75
