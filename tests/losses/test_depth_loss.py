import math

import numpy as np
import pytest
import torch

from vpdr.geometry import random_rotation
from vpdr.losses import ScaleTracker, berhu_loss, depth_nll, viewpoint_loss

SQRT2 = math.sqrt(2.0)


def _maps(seed=0, B=2, H=6, W=7):
    g = torch.Generator().manual_seed(seed)
    d = torch.rand(B, H, W, generator=g, dtype=torch.float64) * 2 + 0.5
    return d, torch.rand(B, H, W, generator=g, dtype=torch.float64) * 0.5 + 0.1, torch.ones(B, H, W,
                                                                                              dtype=torch.float64)


def test_equals_the_papers_formula_for_metric_sequences():
    d, sigma, conf = _maps()
    d_hat = d + 0.1 * torch.randn_like(d)
    expect = (torch.log(SQRT2 * sigma) + SQRT2 * (d - d_hat).abs() / sigma).mean()  # -ln(sqrt2/2s exp(..))
    out = depth_nll(d_hat, sigma, d, conf, scale=1.0)
    torch.testing.assert_close(out["loss_D"], expect)
    assert tuple(out["nll"].shape) == (2,) and out["n_valid"].tolist() == [42, 42]


def test_minimised_at_the_right_scale():
    d, sigma, conf = _maps(1)
    lam_true = torch.tensor([0.3, 4.0], dtype=torch.float64)  # network units per sequence unit
    d_hat = lam_true[:, None, None] * d * (1 + 0.02 * torch.randn_like(d))
    grid = torch.exp(torch.linspace(math.log(0.1), math.log(10.0), 2001, dtype=torch.float64))
    for b in range(2):
        losses = torch.stack([depth_nll(d_hat[b:b + 1], sigma[b:b + 1], d[b:b + 1], conf[b:b + 1],
                                        scale=float(lam))["loss_D"] for lam in grid])
        assert grid[losses.argmin()].item() == pytest.approx(lam_true[b].item(), rel=0.01)


def test_sigma_minimiser_is_sqrt2_times_the_residual():
    sig = torch.linspace(0.01, 3.0, 30000, dtype=torch.float64).view(-1, 1, 1)  # one 1-pixel image each
    d = torch.full_like(sig, 2.0)
    losses = depth_nll(d + 0.5, sig, d, torch.ones_like(d))["nll"]
    sig = sig.flatten()
    assert sig[losses.argmin()].item() == pytest.approx(SQRT2 * 0.5, abs=1e-3)


def test_invalid_pixels_and_holes_are_ignored_without_nan_gradients():
    d, sigma, conf = _maps(2)
    d_hat = (d + 0.1).requires_grad_(True)
    conf = conf.clone()
    conf[0, :2] = 0.0  # invalid in the store
    hole = torch.ones_like(d, dtype=torch.bool)
    hole[1, :, :3] = False  # holes of an augmented view
    d_bad = d.clone()
    d_bad[0, :2] = float("nan")
    d_bad[1, :, :3] = -5.0
    ref = depth_nll(d_hat, sigma, d, conf, mask=hole)
    out = depth_nll(d_hat, sigma, d_bad, conf, mask=hole)
    torch.testing.assert_close(out["loss_D"], ref["loss_D"])
    assert out["n_valid"].tolist() == [42 - 14, 42 - 18]
    out["loss_D"].backward()
    assert torch.isfinite(d_hat.grad).all()
    assert (d_hat.grad[0, :2] == 0).all() and (d_hat.grad[1, :, :3] == 0).all()
    with pytest.raises(ValueError, match="mask"):
        depth_nll(d_hat, sigma, d, conf, mask=hole[:1])


def test_gradcheck_depth_nll():
    d, sigma, conf = _maps(3, B=1, H=3, W=3)
    d_hat = (d + 0.3 * torch.randn_like(d)).requires_grad_(True)
    s = sigma.clone().requires_grad_(True)
    assert torch.autograd.gradcheck(lambda a, b: depth_nll(a, b, d, conf, scale=1.7)["loss_D"], (d_hat, s))


def test_berhu_by_hand():
    d = torch.tensor([[[1.0, 2.0]]], dtype=torch.float64)
    d_hat = torch.tensor([[[1.1, 3.0]]], dtype=torch.float64)  # residuals 0.1, 1.0 -> c = 0.2
    out = berhu_loss(d_hat, d, torch.ones_like(d))
    assert out["c"].item() == pytest.approx(0.2)
    assert out["loss_D"].item() == pytest.approx((0.1 + (1.0 + 0.04) / 0.4) / 2)


def _synthetic_sequence(rng, lam, n=30):
    """Global poses (the network's frame and units) and the same cameras in an SfM sequence's frame
    and units: g_seq = g_global h^-1 with translations divided by lambda."""
    R = random_rotation(rng, n)
    T = rng.normal(size=(n, 3)) * 3.0
    Rh, Th = random_rotation(rng), rng.normal(size=3)
    R_seq = R @ Rh.T
    T_seq = (T - (R_seq @ Th)) / lam
    return [torch.from_numpy(x) for x in (R, T, R_seq, T_seq)]


def test_scale_tracker_converges_to_each_sequences_scale(rng):
    lams = {"seqA": 0.3, "seqB": 1.7, "seqC": 4.0}
    data = {k: _synthetic_sequence(rng, v) for k, v in lams.items()}
    tracker = ScaleTracker(momentum=0.99)
    for _ in range(100):  # 100 batches of 6 pairs (2 per sequence)
        ids, lam_batch = [], []
        for sid, (R, T, R_seq, T_seq) in data.items():
            i = rng.integers(0, 30, 2)
            j = (i + rng.integers(1, 30, 2)) % 30
            # imperfect predicted translations
            noisy_T = T * (1 + 0.05 * torch.from_numpy(rng.normal(size=T.shape)))
            pt = {"R": R[i], "T": noisy_T[i]}
            pu = {"R": R[j], "T": noisy_T[j]}
            out = viewpoint_loss(pt, pu, R_seq[i], T_seq[i], R_seq[j], T_seq[j], metric=False, prob=False)
            ids += [sid, sid]
            lam_batch.append(out["lambda"])
        tracker.update(ids, torch.cat(lam_batch))
    est = tracker.get(list(lams), dtype=torch.float64)
    np.testing.assert_allclose(est.numpy(), list(lams.values()), rtol=0.03)
    assert tracker.count("seqA") == 200
    # metric sequences: always 1, never tracked; unknown ids: the default
    tracker.update(["kf"], torch.tensor([7.0]), metric=True)
    assert tracker.get(["kf", "seqB"], metric=torch.tensor([True, True])).tolist() == [1.0, 1.0]
    assert tracker.get(["never-seen"]).item() == 1.0 and tracker.count("kf") == 0
    # skipped samples: non-finite (no baseline) or non-positive
    tracker.update(["seqA", "seqA"], torch.tensor([float("nan"), 0.0]))
    assert tracker.count("seqA") == 200
    # checkpoint round trip
    other = ScaleTracker()
    other.load_state_dict(tracker.state_dict())
    torch.testing.assert_close(other.get(list(lams)), tracker.get(list(lams)))
