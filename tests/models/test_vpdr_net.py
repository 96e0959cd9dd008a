import numpy as np
import pytest
import torch

from vpdr.baselines.vpnet import VPNet
from vpdr.geometry import intrinsics_matrix, random_rotation
from vpdr.models import ModelConfig, VpDRNet, count_parameters
from vpdr.models.backbone import normalize_intensity


def _K(B, cfg):
    K = intrinsics_matrix(40.0, 42.0, cfg.width / 2 - 0.5, cfg.height / 2 - 0.5)
    return torch.from_numpy(K).float().expand(B, 3, 3).clone()


@pytest.mark.parametrize("B", [1, 3])
def test_output_shapes(B, make_config):
    cfg = make_config()
    torch.manual_seed(0)
    net = VpDRNet(cfg)
    out = net(torch.rand(B, 3, cfg.height, cfg.width), _K(B, cfg))
    H, W, M = cfg.height, cfg.width, cfg.n_support
    shapes = {"R": (B, 3, 3), "T": (B, 3), "sigma_R": (B,), "sigma_T": (B,), "depth": (B, H, W),
              "sigma_depth": (B, H, W), "hc": (B, cfg.hc_channels, *cfg.hc_hw), "S": (B, M, 3),
              "delta": (B, M)}
    for k, s in shapes.items():
        assert tuple(out[k].shape) == s, k
    n = out["P_global"].shape[1]
    lo, hi = cfg.pcl_points_train
    assert lo <= n <= hi  # training: leave-out count drawn in the configured range
    net.eval()
    with torch.no_grad():
        out = net(torch.rand(B, 3, H, W), _K(B, cfg))
    assert out["P_global"].shape[1] == cfg.pcl_points_test


def test_no_depth_ablation_has_viewpoint_only(make_config):
    net = VpDRNet(make_config(depth_branch=False))
    assert net.depth is None and net.pcl is None
    out = net(torch.rand(3, 3, 32, 40), _K(3, net.config))
    assert set(out) == {"R", "T", "sigma_R", "sigma_T", "rot_raw", "hc"}
    assert count_parameters(net) < count_parameters(VpDRNet(make_config()))


def test_normalize_intensity_removes_shading_and_keeps_colour():
    """A Lambertian image is albedo x shading (one factor per pixel for white light): dividing by the
    intensity gives the same map for any shading, a grey pixel stays 0.5 and hue is kept."""
    g = torch.Generator().manual_seed(0)
    albedo = 0.2 + 0.8 * torch.rand(2, 3, 16, 20, generator=g)
    shading = 0.35 + 0.65 * torch.rand(2, 1, 16, 20, generator=g)  # ambient 0.35 + sun, as the generator
    torch.testing.assert_close(normalize_intensity(albedo * shading, eps=0.0), normalize_intensity(albedo, eps=0.0))
    grey = torch.full((1, 3, 2, 2), 0.3)
    torch.testing.assert_close(normalize_intensity(grey, eps=0.0), torch.full_like(grey, 0.5))
    red = normalize_intensity(torch.tensor([0.6, 0.3, 0.3]).view(1, 3, 1, 1), eps=0.0).flatten()
    torch.testing.assert_close(red, torch.tensor([0.75, 0.375, 0.375]))
    # the default eps (kept for near-black pixels): a pixel in shadow (0.35 of its light) still moves
    # less than a fifth of what it moves in the raw image (measured 0.06 vs 0.39 on average)
    lit, dark = normalize_intensity(albedo), normalize_intensity(albedo * 0.35)
    assert (lit - dark).abs().mean() < 0.2 * (albedo - 0.35 * albedo).abs().mean()


def test_normalize_intensity_is_applied_inside_both_networks(make_config):
    torch.manual_seed(0)
    x = torch.rand(2, 3, 32, 40)
    on = VpDRNet(make_config(normalize_intensity=True)).eval()
    off = VpDRNet(make_config()).eval()
    off.load_state_dict(on.state_dict())
    with torch.no_grad():
        torch.testing.assert_close(on(x)["R"], off(normalize_intensity(x))["R"])
        assert (on(x)["R"] - off(x)["R"]).abs().max() > 1e-4
    vp_on = VPNet(make_config(normalize_intensity=True), load_pretrained=False).eval()
    vp_off = VPNet(make_config(), load_pretrained=False).eval()
    vp_off.load_state_dict(vp_on.state_dict())
    with torch.no_grad():
        torch.testing.assert_close(vp_on(x)["logits"], vp_off(normalize_intensity(x))["logits"])


def test_wrong_input_size_is_named(make_config):
    with pytest.raises(ValueError, match=r"expected image \(B, 3, 32, 40\)"):
        VpDRNet(make_config())(torch.rand(1, 3, 30, 40))


def test_point_cloud_input_is_the_backprojected_depth_in_the_global_frame(make_config, rng):
    cfg = make_config()
    net = VpDRNet(cfg).eval()
    B, H, W = 2, cfg.height, cfg.width
    R = torch.from_numpy(random_rotation(rng, B)).float()
    T = torch.from_numpy(rng.normal(size=(B, 3))).float()
    depth = torch.from_numpy(rng.uniform(1.0, 3.0, size=(B, H, W))).float()
    outputs = {"R": R, "T": T, "depth": depth, "sigma_depth": torch.ones(B, H, W),
               "hc": torch.randn(B, cfg.hc_channels, *cfg.hc_hw)}
    K = _K(B, cfg)
    res = net.complete_pointcloud(outputs, K, n_points=64, generator=torch.Generator().manual_seed(1))
    idx, uv = res["pixel_index"], res["uv"]
    torch.testing.assert_close(uv[..., 0], (idx % W).float())
    torch.testing.assert_close(uv[..., 1], (idx // W).float())
    for b in range(B):
        d = depth[b].reshape(-1)[idx[b]]
        ray = torch.linalg.solve(K[b], torch.cat([uv[b], torch.ones(64, 1)], 1).T).T  # K^-1 (u, v, 1)
        p_cam = ray * d[:, None]
        expect = (p_cam - T[b]) @ R[b]  # R^T (p - T) for row vectors
        torch.testing.assert_close(res["P_global"][b], expect, atol=1e-4, rtol=1e-4)
    assert len(set(idx[0].tolist())) == 64  # drawn without replacement
    again = net.complete_pointcloud(outputs, K, n_points=64, generator=torch.Generator().manual_seed(1))
    assert torch.equal(again["pixel_index"], idx)  # a seeded generator reproduces the leave-out


def test_leave_out_draws_pixels_in_proportion_to_confidence(make_config):
    cfg = make_config()
    net = VpDRNet(cfg).eval()
    B, H, W = 1, cfg.height, cfg.width
    sigma = torch.ones(B, H, W)
    sigma[..., W // 2:] = 9.0  # right half 9x less confident: expected share of the left half 0.9
    outputs = {"R": torch.eye(3)[None], "T": torch.zeros(1, 3), "depth": torch.ones(B, H, W),
               "sigma_depth": sigma, "hc": torch.zeros(B, cfg.hc_channels, *cfg.hc_hw)}
    n = 20 * H * W  # > H W: with replacement, so the share is exactly the probability
    res = net.complete_pointcloud(outputs, _K(1, cfg), n_points=n, generator=torch.Generator().manual_seed(0))
    share = (res["uv"][..., 0] < W // 2).float().mean().item()
    assert share == pytest.approx(0.9, abs=0.005)


def test_stage_gradients(make_config):
    cfg = make_config()
    torch.manual_seed(0)
    net = VpDRNet(cfg)
    out = net(torch.rand(2, 3, cfg.height, cfg.width), _K(2, cfg))
    (out["S"].square().mean() + out["delta"].square().sum()).backward()
    # stage 2 (pcl_detach_inputs): Phi_pcl gets gradients, the trunk and Phi_vp do not
    assert net.pcl.support.weight.grad.abs().sum() > 0
    assert all(p.grad is None for p in net.trunk.parameters())
    net.zero_grad(set_to_none=True)
    out = net(torch.rand(2, 3, cfg.height, cfg.width))
    (out["T"].sum() + out["depth"].mean() + out["R"].sum()).backward()
    assert net.trunk.stem[0][0].weight.grad.abs().sum() > 0  # stage 1: everything below the heads


def test_paper_network_builds_with_resnet50_trunk():
    net = VpDRNet(ModelConfig.paper())
    n_trunk = count_parameters(net.trunk)
    # ResNet-50 up to res4 has 8.5M parameters; the 2x2 downsampling filters add 4x their 1x1 weights
    assert 10.5e6 < n_trunk < 11.5e6
    assert net.pcl.support.out_features == 3 * 10_000
    np.testing.assert_equal(net.config.hc_hw, (60, 80))
