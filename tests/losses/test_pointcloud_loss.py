import math

import numpy as np
import pytest
import torch

from vpdr.geometry import random_rotation
from vpdr.losses import (
    chamfer_distance,
    completed_cloud,
    delta_loss,
    nearest_index,
    pointcloud_loss,
    sequence_to_global,
    support_fit_loss,
)


def _tiny():
    S = torch.tensor([[[0.0, 0, 0], [1, 0, 0], [5, 5, 5]]], dtype=torch.float64, requires_grad=True)
    C = torch.tensor([[[0.1, 0, 0], [0.2, 0, 0], [0.9, 0, 0], [1, 1, 0]]], dtype=torch.float64)
    return S, C


def test_hand_computed_fit_masses_and_gradient():
    S, C = _tiny()
    fit = support_fit_loss(S, C)
    # nearest support points: c0, c1 -> s0 (0.1, 0.2); c2, c3 -> s1 (0.1, 1.0); s2 unused
    assert fit["nn_index"].tolist() == [[0, 0, 1, 1]]
    assert fit["l_pcl"].item() == pytest.approx((0.1 + 0.2 + 0.1 + 1.0) / 4)
    torch.testing.assert_close(fit["delta"], torch.tensor([[0.5, 0.5, 0.0]], dtype=torch.float64))
    fit["l_pcl"].sum().backward()
    expect = torch.tensor([[[-0.5, 0, 0], [0.25, -0.25, 0], [0, 0, 0]]], dtype=torch.float64)
    torch.testing.assert_close(S.grad, expect)
    delta_hat = torch.tensor([[0.2, 0.3, 0.5]], dtype=torch.float64)
    assert delta_loss(delta_hat, fit["delta"]).item() == pytest.approx(0.09 + 0.04 + 0.25)
    out = pointcloud_loss({"S": S, "delta": delta_hat}, C)
    assert out["loss_pcl"].item() == pytest.approx(0.35) and out["loss_delta"].item() == pytest.approx(0.38)


def test_hand_computed_chamfer_and_completed_cloud():
    S, C = _tiny()
    ch = chamfer_distance(S, C)
    # s0 -> c0 (0.1), s1 -> c2 (0.1), s2 = (5,5,5) -> c3 = (1,1,0): sqrt(16 + 16 + 25)
    assert ch["pred_to_gt"].item() == pytest.approx((0.1 + 0.1 + math.sqrt(57.0)) / 3)
    assert ch["chamfer"].item() == pytest.approx(0.35 + (0.2 + math.sqrt(57.0)) / 3)
    uniform = torch.full((1, 3), 1 / 3.0, dtype=torch.float64)
    out = pointcloud_loss({"S": S, "delta": uniform}, C, loss="chamfer")
    assert out["loss_pcl"].item() == pytest.approx(ch["chamfer"].item())
    kept = completed_cloud(S.detach(), torch.tensor([[0.2, 0.3, 0.5]]), tau=0.25)
    torch.testing.assert_close(kept[0], S.detach()[0, 1:])
    assert completed_cloud(S.detach()[0], torch.tensor([0.2, 0.3, 0.5]), tau=0.6)[0].shape == (0, 3)


def test_chunked_search_padding_and_gradcheck():
    g = torch.Generator().manual_seed(0)
    S = torch.randn(2, 50, 3, generator=g, dtype=torch.float64)
    C = torch.randn(2, 300, 3, generator=g, dtype=torch.float64)
    full = torch.cdist(C, S).argmin(-1)
    assert torch.equal(nearest_index(C, S, chunk=7), full)
    # a padded batch: NaN padding behind a mask changes nothing
    Cp = torch.cat([C, torch.full((2, 20, 3), float("nan"), dtype=torch.float64)], 1)
    mask = torch.ones(2, 320, dtype=torch.bool)
    mask[:, 300:] = False
    a, b = support_fit_loss(S, C), support_fit_loss(S, Cp, mask)
    torch.testing.assert_close(b["l_pcl"], a["l_pcl"])
    torch.testing.assert_close(b["delta"], a["delta"])
    torch.testing.assert_close(chamfer_distance(S, Cp, mask)["chamfer"], chamfer_distance(S, C)["chamfer"])
    s = S[:1, :8].clone().requires_grad_(True)
    assert torch.autograd.gradcheck(lambda s: chamfer_distance(s, C[:1, :40], chunk=16)["chamfer"], (s,))


def test_sequence_cloud_lands_on_one_global_cloud_from_every_frame(rng):
    # global = lambda R_a x + t_a (a similarity from the sequence to the network's frame); consistent
    # predictions are then g_hat_t = (R_t R_a^T, lambda T_t - R_t R_a^T t_a) for every frame t.
    n, lam = 5, 2.5
    R = torch.from_numpy(random_rotation(rng, n))
    T = torch.from_numpy(rng.normal(size=(n, 3)))
    R_a = torch.from_numpy(random_rotation(rng))
    t_a = torch.from_numpy(rng.normal(size=3))
    R_hat = R @ R_a.T
    T_hat = lam * T - (R_hat @ t_a)
    x = torch.from_numpy(rng.normal(size=(40, 3)))
    y = sequence_to_global(x.expand(n, 40, 3), R, T, R_hat, T_hat, scale=torch.full((n,), lam))
    expect = (lam * x @ R_a.T + t_a).expand(n, 40, 3)
    torch.testing.assert_close(y, expect)
    with pytest.raises(ValueError, match=r"\(B, N, 3\)"):
        sequence_to_global(x, R, T, R_hat, T_hat, 1.0)


def test_shape_errors():
    with pytest.raises(ValueError, match="delta_loss"):
        delta_loss(torch.zeros(2, 3), torch.zeros(2, 4))
    with pytest.raises(ValueError, match="'nn' or 'chamfer'"):
        pred = {"S": torch.zeros(1, 2, 3), "delta": torch.zeros(1, 2)}
        pointcloud_loss(pred, torch.zeros(1, 2, 3), loss="l2")
    np.testing.assert_equal(nearest_index(torch.zeros(1, 4, 3), torch.zeros(1, 2, 3)).shape, (1, 4))
