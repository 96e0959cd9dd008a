"""augment_batch: pose update, samples left alone, leading dimensions, carried maps, the depth the
caller passes, and the new pose checked against a ray-cast scene (consistency and rendering)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from augment_scenes import orbit_camera

from vpdr.augment import AugmentConfig, align_depth_scale, augment_batch
from vpdr.geometry import compose_poses, depth_to_points, invert_pose, transform_points


def toy_batch(lead=(3, 2), H=24, W=32, seed=0):
    g = torch.Generator().manual_seed(seed)
    f = 40.0
    K = torch.tensor([[f, 0, (W - 1) / 2], [0, f, (H - 1) / 2], [0, 0, 1.0]]).expand(*lead, 3, 3).clone()
    v, u = torch.meshgrid(torch.arange(H, dtype=torch.float32), torch.arange(W, dtype=torch.float32),
                          indexing="ij")
    depth = (2.0 + 0.01 * u + 0.02 * v).expand(*lead, H, W).clone()  # a slanted plane
    w = torch.tensor([[0, -0.3, 0.1], [0.3, 0, -0.2], [-0.1, 0.2, 0]])
    R = torch.linalg.matrix_exp(w).expand(*lead, 3, 3)
    return {"image": torch.rand(*lead, 3, H, W, generator=g), "depth": depth, "K": K,
            "R": R.clone(), "T": torch.randn(*lead, 3, generator=g), "conf": torch.full((*lead, H, W), 0.7),
            "seq": torch.arange(lead[0])}


def test_new_pose_is_the_perturbation_composed_with_the_old_one():
    batch = toy_batch()
    out = augment_batch(batch, AugmentConfig(probability=1.0), torch.Generator().manual_seed(1))
    assert out["image"].shape == batch["image"].shape and out["hole"].shape == batch["depth"].shape
    assert bool(out["augmented"].all()) and out["augmented"].shape == (3, 2)
    R_exp, T_exp = compose_poses(out["dR"], out["dT"], batch["R"], batch["T"])
    assert torch.allclose(out["R"], R_exp) and torch.allclose(out["T"], T_exp)
    assert torch.allclose(out["R"], out["dR"] @ batch["R"], atol=1e-6)
    assert torch.equal(out["K"], batch["K"]) and torch.equal(out["seq"], batch["seq"])
    assert float(out["hole"].float().mean()) < 0.3
    # the carried confidence is warped like the image: 0.7 on surfaces, 0 in holes
    assert torch.allclose(out["conf"][~out["hole"]], torch.tensor(0.7))
    assert bool((out["conf"][out["hole"]] == 0).all())


def test_samples_left_alone_are_unchanged_and_draws_are_seeded():
    batch = toy_batch(lead=(16,))
    out = augment_batch(batch, AugmentConfig(probability=0.5), torch.Generator().manual_seed(2))
    a = out["augmented"]
    assert 0 < int(a.sum()) < 16
    for k in ("image", "depth", "R", "T", "conf"):
        assert torch.equal(out[k][~a], batch[k][~a])
    assert not bool(out["hole"][~a].any())
    assert not torch.allclose(out["R"][a], batch["R"][a])
    again = augment_batch(batch, AugmentConfig(probability=0.5), torch.Generator().manual_seed(2))
    assert all(torch.equal(out[k], again[k]) for k in out)


@pytest.mark.parametrize("cfg", [AugmentConfig(enabled=False, probability=1.0),
                                 AugmentConfig(probability=0.0)])
def test_switched_off(cfg):
    batch = toy_batch()
    out = augment_batch(batch, cfg, torch.Generator().manual_seed(0))
    assert all(torch.equal(out[k], batch[k]) for k in batch)
    assert not bool(out["augmented"].any()) and not bool(out["hole"].any())


def test_a_draw_that_picks_no_sample_returns_the_batch_unchanged():
    batch = toy_batch(lead=(2,))
    # find a seed whose first draw picks neither of the 2 samples at probability 0.1
    seed = next(s for s in range(100)
                if not bool((torch.rand(2, generator=torch.Generator().manual_seed(s)) < 0.1).any()))
    out = augment_batch(batch, AugmentConfig(probability=0.1), torch.Generator().manual_seed(seed))
    assert not bool(out["augmented"].any()) and not bool(out["hole"].any())
    assert all(torch.equal(out[k], batch[k]) for k in batch)
    assert torch.equal(out["dR"], torch.eye(3).expand(2, 3, 3)) and not bool(out["dT"].any())


def test_the_caller_chooses_the_warping_depth():
    # sensor depth missing everywhere, the network's depth complete: warp with the latter
    batch = toy_batch(lead=(4,))
    net_depth = batch["depth"].clone()
    batch["depth"] = torch.zeros_like(net_depth)
    cfg = AugmentConfig(probability=1.0)
    with_sensor = augment_batch(batch, cfg, torch.Generator().manual_seed(0))
    with_net = augment_batch(batch, cfg, torch.Generator().manual_seed(0), depth=net_depth)
    assert bool(with_sensor["hole"].all())
    assert float(with_net["hole"].float().mean()) < 0.3
    with pytest.raises(ValueError, match="depth"):
        augment_batch(batch, cfg, depth=net_depth[:, :5])


def test_align_depth_scale_recovers_a_per_sample_scale_despite_holes_and_outliers():
    g = torch.Generator().manual_seed(3)
    ref = 1.0 + torch.rand(2, 3, 10, 12, generator=g)
    scale = torch.tensor([[0.5, 2.0, 7.0], [1.0, 0.1, 3.0]])
    pred = ref / scale[..., None, None]
    ref = ref.clone()
    ref[..., :3, :] = 0.0  # sensor holes
    ref[..., 5, :4] *= 10.0  # outliers
    ref[1, 2] = 0.0  # a sample without any reference: scale 1
    out = align_depth_scale(pred, ref)
    assert torch.allclose(out[0], pred[0] * scale[0, :, None, None], rtol=1e-6)
    assert torch.allclose(out[1, :2], pred[1, :2] * scale[1, :2, None, None], rtol=1e-6)
    assert torch.equal(out[1, 2], pred[1, 2])


def test_missing_keys_raise():
    batch = toy_batch()
    del batch["K"]
    with pytest.raises(ValueError, match="'K'"):
        augment_batch(batch, AugmentConfig())


def world_points(depth, K, R, T):
    """(N, 3) world points of the valid pixels of a (H, W) depth map seen from pose (R, T)."""
    X = depth_to_points(depth.double().numpy(), K).reshape(-1, 3)
    X = X[X[:, 2] > 0]
    Ri, Ti = invert_pose(R, T)
    return transform_points(Ri, Ti, X), X[:, 2]


def test_new_pose_reprojects_the_new_depth_onto_the_scene_and_renders_like_it(scene, small_K):
    """The pose consistency check: D* seen from g* lies on the same surfaces as D seen from g
    (distance to the ray-cast scene / depth), and f* matches a render of the scene from g*."""
    K, H, W = small_K
    R, T = orbit_camera(0.0)
    view = scene.render(K, R, T, H, W)
    B = 6
    batch = {"image": view["image"].expand(B, 3, H, W), "depth": view["depth"].expand(B, H, W),
             "K": torch.from_numpy(K).float().expand(B, 3, 3), "R": torch.from_numpy(R).expand(B, 3, 3),
             "T": torch.from_numpy(T).expand(B, 3)}
    cfg = AugmentConfig(probability=1.0)
    out = augment_batch(batch, cfg, torch.Generator().manual_seed(0))
    good, wrong, psnr = [], [], []
    for b in range(B):
        Rn, Tn = out["R"][b].numpy(), out["T"][b].numpy()
        Dn = torch.where(out["hole"][b], torch.zeros(()), out["depth"][b])
        Xw, z = world_points(Dn, K, Rn, Tn)
        good.append(scene.distance(Xw) / z)
        # a wrong composition (perturbation applied on the world side) must fail the same check
        Rw, Tw = compose_poses(R, T, out["dR"][b].double().numpy(), out["dT"][b].double().numpy())
        Xw, z = world_points(Dn, K, Rw, Tw)
        wrong.append(np.median(scene.distance(Xw) / z))
        truth = scene.render(K, Rn, Tn, H, W)
        m = truth["mask"] & ~out["hole"][b]
        mse = ((out["image"][b] - truth["image"]) ** 2).mean(0)[m].mean()
        psnr.append(float(-10 * torch.log10(mse)))
    good = np.concatenate(good)
    # measured: median 1.7e-5, 98.1% below 1e-3 (the rest: 1-pixel silhouettes and creases)
    assert np.median(good) < 1e-4
    assert np.mean(good < 1e-3) > 0.97
    assert min(wrong) > 1e-2  # measured >= 0.05
    assert min(psnr) > 25.0, psnr  # measured 29.9-32.2 dB on non-hole object pixels
