"""Qualitative figures 3, 5, 6 (vpdr.evaluate.figures) on a synthetic sphere scene.

The scene is analytic: a sphere of radius 0.5 m at the world origin seen by cameras on a circle, so the
object mask and GT depth of every pixel come from ray-sphere intersection, independently of
vpdr.geometry.project which the figures use.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from matplotlib.image import imread

from vpdr.evaluate.figures import (
    CategoryFigureInputs,
    FigureConfig,
    adjusted_viewpoints,
    category_panels,
    completed_clouds,
    overlay_points,
    plot_completion,
    plot_depth_maps,
    plot_viewpoints,
    write_figures,
)
from vpdr.evaluate.run import EvalConfig
from vpdr.evaluate.testsets import TestSet as EvalTestSet
from vpdr.evaluate.testsets import load_single_image
from vpdr.geometry import intrinsics_matrix, look_at, random_rotation
from vpdr.models import ModelConfig, VpDRNet
from vpdr.synth import SynthConfig, generate_sequence, generate_testset
from vpdr.train.checkpoint import save_checkpoint

H, W, RADIUS = 48, 64, 0.5


def sphere_points(n: int, rng) -> np.ndarray:
    u = rng.normal(size=(n, 3))
    return RADIUS * u / np.linalg.norm(u, axis=1, keepdims=True)


def _cast(K, T, u, v):
    """Ray-sphere test of pixel coordinates (u, v): hit (bool) and z-depth of the front surface."""
    d = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(K).T  # rays with z = 1, camera frame
    c = T  # the sphere's centre (world origin) in the camera frame
    # |t d - c|^2 = r^2: a t^2 - 2 b t + (|c|^2 - r^2) = 0
    a, b = (d * d).sum(-1), d @ c
    disc = b * b - a * (c @ c - RADIUS**2)
    return disc >= 0, (b - np.sqrt(np.maximum(disc, 0))) / a


def render_sphere(K, R, T, sub: int = 4):
    """Mask (H, W) and z-depth (H, W) (0 off the object) of the sphere, by ray casting.

    A pixel is on the mask when the object covers any of its ``sub x sub`` sample points (the
    pixel's area, not only its centre: surface points project up to the silhouette's edge).
    """
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    off = (np.arange(sub) + 0.5) / sub - 0.5
    mask = np.zeros((H, W), bool)
    for dv in off:
        for du in off:
            mask |= _cast(K, T, u + du, v + dv)[0]
    hit, t = _cast(K, T, u, v)
    return mask, np.where(hit, t, 0.0).astype(np.float32)


def sphere_testset(name: str, n: int = 8, seed: int = 0) -> EvalTestSet:
    rng = np.random.default_rng(seed)
    K = intrinsics_matrix(50.0, 50.0, (W - 1) / 2, (H - 1) / 2)
    az = np.linspace(0, 2 * np.pi, n, endpoint=False)
    eyes = np.stack([3 * np.cos(az), 3 * np.sin(az), 0.8 + 0.3 * np.sin(3 * az)], 1)
    R, T = look_at(eyes, np.zeros((n, 3)))
    masks, depth = zip(*(render_sphere(K, R[i], T[i]) for i in range(n)), strict=True)
    masks, depth = np.stack(masks), np.stack(depth)
    images = np.where(masks[..., None], np.array([200, 60, 40], np.uint8), np.uint8(20)).astype(np.uint8)
    fit = np.zeros(n, bool)
    fit[: n // 2] = True
    heldout = name == "heldout-sequences"
    return EvalTestSet(name=name, images=images, K=np.repeat(K[None], n, 0), R=R, T=T,
                   fit=np.ones(n, bool) if heldout else fit, test=np.ones(n, bool) if heldout else ~fit,
                   instance=np.zeros(n, int), clouds=[sphere_points(4000, rng)], masks=masks,
                   depth=depth if heldout else None, group=np.zeros(n, int))


def gauge(ts: EvalTestSet, s: float, seed: int = 1):
    """The GT poses expressed in another world frame X' = s Q X + t and units x s (an SfM gauge)."""
    rng = np.random.default_rng(seed)
    Q, t = random_rotation(rng), rng.normal(size=3)
    R_hat = ts.R @ Q.T
    T_hat = s * ts.T - (R_hat @ t)
    return R_hat, T_hat, (s, Q, t)


def on_mask_fraction(ts: EvalTestSet, R, T) -> np.ndarray:
    fr = []
    for i in range(len(ts)):
        uv, vis = overlay_points(ts.clouds[0], ts.K[i], R[i], T[i], (H, W))
        assert vis.mean() == 1.0  # the whole sphere is in the image
        px = np.round(uv[vis]).astype(int)
        fr.append(ts.masks[i][px[:, 1], px[:, 0]].mean())
    return np.array(fr)


def test_gt_points_at_gt_pose_land_on_the_mask():
    ts = sphere_testset("single-image")
    assert np.all(on_mask_fraction(ts, ts.R, ts.T) >= 0.95)
    # A wrong viewpoint misses the object: shifted 0.9 m sideways the points fall off the mask.
    uv, vis = overlay_points(ts.clouds[0], ts.K[0], ts.R[0], ts.T[0] + [0.9, 0, 0], (H, W))
    px = np.round(uv[vis]).astype(int)
    assert ts.masks[0][px[:, 1], px[:, 0]].mean() < 0.2


@pytest.mark.parametrize("metric,s", [(False, 3.7), (True, 1.0)])
def test_adjusted_predictions_in_another_gauge_recover_the_gt_viewpoint(metric, s):
    ts = sphere_testset("single-image")
    R_hat, T_hat, _ = gauge(ts, s)
    R, T, e_R = adjusted_viewpoints(ts, R_hat, T_hat, metric)
    np.testing.assert_allclose(R, ts.R, atol=1e-6)
    np.testing.assert_allclose(T, ts.T, atol=1e-6)
    assert np.max(e_R) < 1e-3
    assert np.all(on_mask_fraction(ts, R, T) >= 0.95)


def test_adjusted_viewpoints_report_the_rotation_error():
    ts = sphere_testset("single-image")
    # Fit images exact, scored images rotated by 20 degrees about the camera's z axis.
    a = np.deg2rad(20)
    Rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    R_hat = np.where(ts.fit[:, None, None], ts.R, Rz @ ts.R)
    _, _, e_R = adjusted_viewpoints(ts, R_hat, ts.T, metric=True)
    np.testing.assert_allclose(e_R[ts.fit], 0, atol=1e-6)
    np.testing.assert_allclose(e_R[ts.test], 20.0, atol=1e-6)


def test_completed_clouds_are_the_gt_cloud_in_the_camera_after_zeta():
    ts = sphere_testset("heldout-sequences", n=3)
    s = 2.5
    R_hat, T_hat, (_, Q, t) = gauge(ts, s)
    G = ts.clouds[0][:200]
    S = np.repeat((s * G @ Q.T + t)[None], 3, 0)  # support points = GT cloud in the predicted frame
    M = S.shape[1]
    delta = np.full((3, M), 0.1 / M)
    delta[:, :150] = 2.0 / M  # kept with tau = 0.5: the first 150 points
    pred = {"S": S, "delta": delta, "R": R_hat, "T": T_hat}
    completed, gt = completed_clouds(pred, ts.R, ts.T, [G] * 3, tau=0.5, metric=False)
    for i in range(3):
        assert completed[i].shape == (150, 3) and gt[i].shape == (200, 3)
        # zeta rescales by the centroid ratio of different subsets: compare up to that one scale.
        cam = G[:150] @ ts.R[i].T + ts.T[i]
        ratio = np.linalg.norm(completed[i], axis=1) / np.linalg.norm(cam, axis=1)
        np.testing.assert_allclose(ratio, ratio[0], rtol=1e-9)
        assert abs(ratio[0] - 1) < 0.05
    # Metric data: no rescaling, exact.
    R_hat, T_hat, (_, Q, t) = gauge(ts, 1.0)
    pred = {"S": np.repeat((G @ Q.T + t)[None], 3, 0), "delta": delta, "R": R_hat, "T": T_hat}
    completed, _ = completed_clouds(pred, ts.R, ts.T, [G] * 3, tau=0.5, metric=True)
    np.testing.assert_allclose(completed[1], G[:150] @ ts.R[1].T + ts.T[1], atol=1e-9)


def tiny_model_config() -> ModelConfig:
    return ModelConfig(height=32, width=40, base_width=8, blocks=(1, 1, 1), hc_channels=16,
                       vp_channels=(16, 16, 16), depth_channels=(8, 8), pcl_width=16, pcl_blocks=(1, 1),
                       n_support=32, pcl_points_train=(10, 50), pcl_points_test=50)


def png_shape(path):
    return imread(path).shape[:2]


def test_figure_pngs_have_the_panel_grid_size(tmp_path):
    ts = sphere_testset("heldout-sequences", n=5)
    e_R = np.arange(5.0)
    plot_viewpoints(tmp_path / "v.png", ts.images, ts.K, [ts.clouds[0]] * 5, ts.R, ts.T, e_R, columns=3,
                    panel=1.0, dpi=50)
    assert png_shape(tmp_path / "v.png") == (2 * 50, 3 * 50)
    rng = np.random.default_rng(0)
    depth = ts.depth[:, ::2, ::2] + rng.normal(scale=0.01, size=(5, H // 2, W // 2)).astype(np.float32)
    plot_depth_maps(tmp_path / "d.png", ts.images, depth, np.ones_like(depth), ts.depth, panel=1.0, dpi=40)
    assert png_shape(tmp_path / "d.png") == (5 * 40, 4 * 40)
    clouds = [ts.clouds[0] @ ts.R[i].T + ts.T[i] for i in range(5)]
    plot_completion(tmp_path / "c.png", ts.images, clouds, clouds, panel=1.0, dpi=40)
    assert png_shape(tmp_path / "c.png") == (5 * 40, 5 * 40)
    # Overlay pixels are drawn: the viewpoints figure is not the plain images (object red, points viridis).
    img = imread(tmp_path / "v.png")[..., :3]
    assert (np.abs(img[..., 1] - img[..., 0]) > 0.2).mean() > 0.002


def test_figures_reject_mismatched_shapes(tmp_path):
    ts = sphere_testset("heldout-sequences", n=4)
    p = tmp_path / "x.png"
    with pytest.raises(ValueError, match="K"):
        plot_viewpoints(p, ts.images, ts.K[:3], [ts.clouds[0]] * 4, ts.R, ts.T, np.zeros(4))
    with pytest.raises(ValueError, match="images"):
        plot_viewpoints(p, ts.images[0], ts.K, [ts.clouds[0]] * 4, ts.R, ts.T, np.zeros(4))
    with pytest.raises(ValueError, match="sigma_depth"):
        plot_depth_maps(p, ts.images, ts.depth, ts.depth[:, :10], ts.depth)
    with pytest.raises(ValueError, match="gt_depth"):
        plot_depth_maps(p, ts.images, ts.depth, ts.depth, ts.depth[:2])
    with pytest.raises(ValueError, match="completed"):
        plot_completion(p, ts.images, [np.zeros((5, 2))] * 4, [np.zeros((5, 3))] * 4)
    with pytest.raises(ValueError, match="gt"):
        plot_completion(p, ts.images, [np.zeros((5, 3))] * 4, [np.zeros((5, 3))] * 3)
    with pytest.raises(ValueError, match="points"):
        overlay_points(np.zeros((5, 2)), ts.K[0], ts.R[0], ts.T[0], (H, W))
    with pytest.raises(ValueError, match="R_pred"):
        adjusted_viewpoints(ts, ts.R[:2], ts.T[:2], metric=True)
    assert not p.exists()


def test_category_panels_of_an_untrained_network(tmp_path):
    torch.manual_seed(0)
    model = VpDRNet(tiny_model_config()).eval()
    tsets = [sphere_testset("single-image", n=8), sphere_testset("heldout-sequences", n=6, seed=1)]
    fig = FigureConfig(n_images=3)
    panels = category_panels(model, tsets, "sphere", metric=False, cfg=EvalConfig(tau=0.0), fig_cfg=fig,
                             seed=0)
    assert set(panels) == {"viewpoints", "depth", "completion"}
    v = panels["viewpoints"]
    assert len(v["images"]) == 3 and np.all(v["e_R"] >= 0) and np.all(v["e_R"] <= 180)
    # Figure 3 shows scored images of the single-image set only (never the ones that fit T_G).
    assert all(any(np.array_equal(im, tsets[0].images[i]) for i in np.flatnonzero(tsets[0].test))
               for im in v["images"])
    d = panels["depth"]
    assert d["depth"].shape == (3, 32, 40) and d["gt_depth"].shape == (3, H, W)
    c = panels["completion"]
    assert [len(x) for x in c["completed"]] == [32] * 3  # tau = 0 keeps all M support points


def test_write_figures_from_a_checkpoint_and_generated_test_sets(tmp_path):
    """The DAG's path: a saved checkpoint, a generated single-image test set and held-out sequence."""
    torch.manual_seed(0)
    model_cfg = tiny_model_config()
    save_checkpoint(tmp_path / "stage2.pt", VpDRNet(model_cfg), model_cfg, 0, {})
    synth = SynthConfig(height=60, width=80, n_frames=(6, 6), max_step_deg=0.0, gt_points=1000, n_clutter=3,
                        test_instances=2, test_render_height=120, test_render_width=160)
    generate_sequence("car", 0, tmp_path / "seq", tmp_path / "gt", synth, seed=3)
    generate_testset("car", tmp_path / "testset", synth, seed=3, n_images=6)
    inputs = [CategoryFigureInputs("car", "rgb", tmp_path / "stage2.pt", tmp_path / "testset",
                                   [tmp_path / "seq"], [tmp_path / "gt"])]
    out = [tmp_path / "figures" / f for f in ("v.png", "d.png", "c.png")]
    write_figures(inputs, *out, EvalConfig(frames_per_sequence=4),
                  FigureConfig(n_images=2, panel_inches=1.0, dpi=40, max_points=300), seed=0)
    assert [png_shape(p) for p in out] == [(40, 80), (80, 160), (80, 200)]
    # The generated test set's GT cloud at its GT pose lands on its masks (conventions of real inputs;
    # masks are sampled at pixel centres, so thin parts lose a few points at their edges).
    ts = load_single_image(tmp_path / "testset")
    for i in range(len(ts)):
        uv, vis = overlay_points(ts.clouds[ts.instance[i]], ts.K[i], ts.R[i], ts.T[i], ts.images[i].shape)
        px = np.round(uv[vis]).astype(int)
        assert vis.mean() > 0.99 and ts.masks[i][px[:, 1], px[:, 0]].mean() >= 0.9
