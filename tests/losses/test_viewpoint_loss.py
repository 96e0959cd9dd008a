import math

import numpy as np
import pytest
import torch

from vpdr.geometry import compose_poses, random_rotation, rotation_6d_to_matrix, so3_exp
from vpdr.losses import (
    gaussian_translation_nll,
    laplace_rotation_nll,
    pair_scale,
    rotation_loss,
    translation_loss,
    viewpoint_loss,
)

SQRT2 = math.sqrt(2.0)


def _t(x):
    return torch.from_numpy(np.asarray(x, dtype=np.float64))


def _sequence(rng, n):
    """n world-to-camera poses of one sequence, in float64 torch."""
    return _t(random_rotation(rng, n)), _t(rng.normal(size=(n, 3)) * 2.0)


def _pairs(rng, n_frames=10, n_pairs=16):
    R, T = _sequence(rng, n_frames)
    i = torch.from_numpy(rng.integers(0, n_frames, n_pairs))
    j = (i + torch.from_numpy(rng.integers(1, n_frames, n_pairs))) % n_frames  # t' != t
    return R, T, i, j


def _pred(R, T, sig_R=None, sig_T=None):
    B = R.shape[0]
    return {"R": R, "T": T, "sigma_R": torch.full((B,), 0.3, dtype=R.dtype) if sig_R is None else sig_R,
            "sigma_T": torch.full((B,), 0.2, dtype=R.dtype) if sig_T is None else sig_T}


@pytest.mark.parametrize("metric", [True, False])
def test_losses_invariant_to_the_sequence_gauge(rng, metric):
    R, T, i, j = _pairs(rng)
    pred_R, pred_T = _sequence(rng, 10)  # arbitrary predictions, per frame
    pt, pu = _pred(pred_R[i], pred_T[i]), _pred(pred_R[j], pred_T[j])
    ref = viewpoint_loss(pt, pu, R[i], T[i], R[j], T[j], metric=metric)
    # g -> g h for one random h in SE(3) (the paper's eq. 1) and, for SfM, T -> lambda T
    Rh, Th = _t(random_rotation(rng)), _t(rng.normal(size=3))
    R2, T2 = compose_poses(R, T, Rh.expand(10, 3, 3), Th.expand(10, 3))
    lam = 1.0 if metric else 3.7
    T2 = lam * T2
    new = viewpoint_loss(pt, pu, R2[i], T2[i], R2[j], T2[j], metric=metric)
    for k in ("l_R", "l_T", "L_R", "L_T"):
        torch.testing.assert_close(new[k], ref[k], rtol=0, atol=1e-10)
    assert ref["l_R"].min() > 0.1 and ref["l_T"].min() > 0.01  # the test is not vacuous


def test_metric_translation_loss_sees_the_scale_sfm_does_not(rng):
    R, T, i, j = _pairs(rng)
    p = _pred(R, T)
    pt = {k: v[i] for k, v in p.items()}
    pu = {k: v[j] for k, v in p.items()}
    sfm = viewpoint_loss(pt, pu, R[i], 2.0 * T[i], R[j], 2.0 * T[j], metric=False)["l_T"]
    met = viewpoint_loss(pt, pu, R[i], 2.0 * T[i], R[j], 2.0 * T[j], metric=True)["l_T"]
    assert sfm.abs().max() < 1e-12 and met.min() > 1e-3
    per_sample = torch.from_numpy(np.arange(16) % 2 == 0)  # mixed batch
    mixed = viewpoint_loss(pt, pu, R[i], 2.0 * T[i], R[j], 2.0 * T[j], metric=per_sample)["l_T"]
    torch.testing.assert_close(mixed, torch.where(per_sample, met, sfm))


@pytest.mark.parametrize("metric", [True, False])
def test_zero_at_the_truth_up_to_gauge_and_scale(rng, metric):
    R, T, i, j = _pairs(rng)
    Rh, Th = _t(random_rotation(rng)), _t(rng.normal(size=3))
    Rp, Tp = compose_poses(R, T, Rh.expand(10, 3, 3), Th.expand(10, 3))  # the "global" frame
    if not metric:
        Tp = 0.25 * Tp  # network units: the SfM scale is arbitrary
    out = viewpoint_loss(_pred(Rp[i], Tp[i]), _pred(Rp[j], Tp[j]), R[i], T[i], R[j], T[j], metric=metric,
                         prob=False)
    assert out["l_R"].abs().max() < 1e-7 and out["l_T"].abs().max() < 1e-7
    assert out["loss_R"] == out["l_R"].mean() and "L_R" not in out
    lam = out["lambda"]
    torch.testing.assert_close(lam, torch.full_like(lam, 1.0 if metric else 0.25))


def test_rotation_loss_is_sqrt2_times_the_angle(rng):
    axis = rng.normal(size=(5, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    ang = np.array([0.0, 1e-6, 0.5, 2.0, math.pi - 1e-6])
    R_rel = _t(random_rotation(rng, 5))
    R_hat = _t(so3_exp(axis * ang[:, None])) @ R_rel
    torch.testing.assert_close(rotation_loss(R_hat, R_rel), SQRT2 * _t(ang), rtol=0, atol=1e-7)


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-6, 1e-3, 1.0, math.pi - 1e-3, math.pi - 1e-6, math.pi - 1e-9,
                                   math.pi])
def test_rotation_loss_gradient_is_finite_at_and_near_identity_and_pi(angle, rng):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    R_rel = _t(random_rotation(rng))
    R_hat = _t(so3_exp(axis * angle)) @ R_rel
    # through the network's 6D parametrization, as in training (float64 and float32)
    for dtype in (torch.float64, torch.float32):
        x = torch.cat([R_hat[:, 0], R_hat[:, 1]]).to(dtype).requires_grad_(True)
        loss = rotation_loss(rotation_6d_to_matrix(x)[None], R_rel[None].to(dtype)).sum()
        (g,) = torch.autograd.grad(loss, x)
        assert torch.isfinite(g).all()
    # and through the angle itself: d l_R / d theta = sqrt(2) inside (0, pi), 0 at the identity
    theta = torch.tensor(angle, dtype=torch.float64, requires_grad=True)
    Rt = so3_exp(torch.as_tensor(axis) * theta) @ R_rel
    (dtheta,) = torch.autograd.grad(rotation_loss(Rt[None], R_rel[None]).sum(), theta)
    assert torch.isfinite(dtheta)
    if 0.0 < angle < math.pi:
        assert dtheta.item() == pytest.approx(SQRT2, abs=1e-4)


def test_probabilistic_losses_reduce_to_deterministic_ones_at_fixed_sigma(rng):
    R, T, i, j = _pairs(rng, n_pairs=32)
    pR, pT = _sequence(rng, 10)
    B = 32
    s_R = torch.full((B,), 0.35, dtype=torch.float64)  # per frame: the pair's sigma is 0.7
    s_T = torch.full((B,), 0.6, dtype=torch.float64)
    out = viewpoint_loss(_pred(pR[i], pT[i], s_R, s_T), _pred(pR[j], pT[j], s_R, s_T), R[i], T[i], R[j], T[j],
                         metric=True)
    torch.testing.assert_close(out["sigma_R"], 2 * s_R)
    c_R = out["L_R"] - SQRT2 * out["l_R"] / 0.7
    c_T = out["L_T"] - out["l_T"] ** 2 / (2 * 1.2**2)
    assert out["l_R"].std() > 0.1 and out["l_T"].std() > 0.1
    torch.testing.assert_close(c_R, torch.full_like(c_R, math.log(0.7 / SQRT2)), rtol=0, atol=1e-12)
    torch.testing.assert_close(c_T, torch.full_like(c_T, 3 * math.log(1.2) + 1.5 * math.log(2 * math.pi)),
                               rtol=0, atol=1e-12)


def test_nll_minimisers_and_normalisation():
    sig = torch.linspace(0.05, 5.0, 20000, dtype=torch.float64)
    l = torch.tensor(0.8, dtype=torch.float64)
    assert sig[laplace_rotation_nll(l, sig).argmin()].item() == pytest.approx(SQRT2 * 0.8, abs=1e-3)
    best_T = sig[gaussian_translation_nll(l, sig).argmin()].item()
    assert best_T == pytest.approx(0.8 / math.sqrt(3), abs=1e-3)
    # exp(-L_R) is a density over l_R >= 0, exp(-L_T) over the 3-D residual
    x = torch.linspace(0, 60, 600001, dtype=torch.float64)
    density_R = torch.exp(-laplace_rotation_nll(x, torch.tensor(0.7)))
    assert torch.trapezoid(density_R, x).item() == pytest.approx(1.0)
    shell = 4 * math.pi * x**2 * torch.exp(-gaussian_translation_nll(x, torch.tensor(0.7)))
    assert torch.trapezoid(shell, x).item() == pytest.approx(1.0)


def test_gradcheck_of_the_full_probabilistic_loss(rng):
    R, T, i, j = _pairs(rng, n_pairs=4)
    i, j = torch.tensor([0, 1, 2, 3]), torch.tensor([4, 5, 6, 7])
    x = torch.randn(8, 6, dtype=torch.float64, requires_grad=True)
    Tp = torch.randn(8, 3, dtype=torch.float64, requires_grad=True)
    s = torch.rand(8, 2, dtype=torch.float64).add(0.2).requires_grad_(True)

    def f(x, Tp, s, metric):
        Rp = rotation_6d_to_matrix(x)
        pt = _pred(Rp[i], Tp[i], s[i, 0], s[i, 1])
        pu = _pred(Rp[j], Tp[j], s[j, 0], s[j, 1])
        out = viewpoint_loss(pt, pu, R[i], T[i], R[j], T[j], metric=metric)
        return out["loss_R"] + out["loss_T"]

    for metric in (True, False):
        assert torch.autograd.gradcheck(lambda *a, m=metric: f(*a, m), (x, Tp, s))


def test_pair_scale_and_shape_errors(rng):
    R, T = _sequence(rng, 4)
    lam = pair_scale(R[:2], T[:2], R[2:], T[2:], 5.0 * T[:2], 5.0 * T[2:])
    torch.testing.assert_close(lam, torch.full((2,), 5.0, dtype=torch.float64))
    assert torch.isnan(pair_scale(R[:1], T[:1], R[:1], T[:1], T[:1], T[:1])).all()  # t = t': no baseline
    with pytest.raises(ValueError, match=r"expected R \(B, 3, 3\) and T \(B, 3\)"):
        viewpoint_loss(_pred(R, T), _pred(R, T), R, T[:, :2], R, T, metric=True)
    with pytest.raises(ValueError, match="metric"):
        translation_loss(T, T, metric=torch.ones(3, dtype=torch.bool))
