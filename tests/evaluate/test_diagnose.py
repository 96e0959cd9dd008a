"""The background-dependence diagnostic (vpdr.evaluate.diagnose): the edited test images."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from vpdr.evaluate.diagnose import VARIANTS, background_dependence, box_only_poses, edited_images
from vpdr.evaluate.predictions import vpdr_outputs
from vpdr.evaluate.run import EvalConfig, absolute_errors, pose_metrics
from vpdr.evaluate.testsets import TestSet as EvalTestSet
from vpdr.geometry import geodesic_angle, intrinsics_matrix, random_rotation
from vpdr.models import ModelConfig, VpDRNet

H, W = 60, 80


def _testset(n=6, seed=0):
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
    # smooth images (bilinear resampling is then accurate to a grey level or two)
    images = np.stack([np.stack([(120 + 100 * np.sin(0.11 * xx + i) * np.cos(0.07 * yy - c)) for c in range(3)], -1)
                       for i in range(n)]).round().astype(np.uint8)
    masks = np.zeros((n, H, W), bool)
    for i in range(n):
        x0, y0 = rng.integers(5, 30), rng.integers(5, 25)
        masks[i, y0:y0 + rng.integers(10, 25), x0:x0 + rng.integers(15, 40)] = True
    K = np.repeat(intrinsics_matrix(70.0, 70.0, 39.5, 29.5)[None], n, 0)
    R = random_rotation(rng, n)
    T = rng.normal(size=(n, 3)) + [0, 0, 4]
    fit = np.arange(n) < n // 2
    return EvalTestSet(name="heldout-sequences", images=images, K=K, R=R, T=T, fit=fit, test=~fit,
                   instance=np.zeros(n, int), masks=masks, group=np.zeros(n, int))


def test_backgrounds_and_objects_are_replaced_where_the_mask_says():
    ts = _testset()
    m = ts.masks
    grey, K = edited_images(ts, "grey background")
    np.testing.assert_array_equal(grey[m], ts.images[m])
    assert len(np.unique(grey[~m].reshape(-1, 3), axis=0)) == 1
    np.testing.assert_array_equal(K, ts.K)
    removed, _ = edited_images(ts, "object removed")
    np.testing.assert_array_equal(removed[~m], ts.images[~m])
    assert len(np.unique(removed[m].reshape(-1, 3), axis=0)) == 1
    boxed, _ = edited_images(ts, "object box removed")
    for i in range(len(ts)):
        vs, us = np.nonzero(m[i])
        inside = np.zeros_like(m[i])
        inside[vs.min():vs.max() + 1, us.min():us.max() + 1] = True
        np.testing.assert_array_equal(boxed[i][~inside], ts.images[i][~inside])
        assert len(np.unique(boxed[i][inside].reshape(-1, 3), axis=0)) == 1
    other, _ = edited_images(ts, "other background")
    j = (np.arange(len(ts)) + len(ts) // 2) % len(ts)
    for i in range(len(ts)):
        np.testing.assert_array_equal(other[i][m[i]], ts.images[i][m[i]])
        np.testing.assert_array_equal(other[i][~m[i]], ts.images[j[i]][~m[i]])
    orig, _ = edited_images(ts, "original")
    assert orig is ts.images


def test_object_crop_keeps_the_camera_and_frames_the_mask_box():
    ts = _testset()
    crops, Kc = edited_images(ts, "object crop", crop_margin=1.1)
    assert crops.shape == ts.images.shape
    for i in range(len(ts)):
        vs, us = np.nonzero(ts.masks[i])
        # the same ray (camera unchanged, only K) lands where the crop shows the same colour
        for u, v in [(us.min(), vs.min()), (us.max(), vs.max()), (int(us.mean()), int(vs.mean()))]:
            x = np.linalg.inv(ts.K[i]) @ [u, v, 1.0]
            uc, vc, _ = Kc[i] @ x
            a, b = int(round(uc)), int(round(vc))
            assert 0 <= a < W and 0 <= b < H
            s = Kc[i][0, 0] / ts.K[i][0, 0]
            if abs(uc - a) < 0.5 / max(s, 1) and abs(vc - b) < 0.5 / max(s, 1):
                np.testing.assert_allclose(crops[i, b, a], ts.images[i, v, u], atol=40)
        # the mask box spans 1 / 1.1 of the crop in its limiting direction
        w = (us.max() - us.min() + 1) * Kc[i][0, 0] / ts.K[i][0, 0]
        h = (vs.max() - vs.min() + 1) * Kc[i][1, 1] / ts.K[i][1, 1]
        assert max(w / W, h / H) == pytest.approx(1 / 1.1, rel=1e-6)


def test_original_variant_is_the_table_row_and_every_variant_is_scored():
    ts = _testset(n=8)
    torch.manual_seed(0)
    model = VpDRNet(ModelConfig()).eval()
    rows = background_dependence(model, ts, metric=True, K_train=ts.K[0] * [[0.5], [0.5], [1]])
    assert [r["variant"] for r in rows] == [*VARIANTS, "training intrinsics"]
    p = vpdr_outputs(model, ts.images, ts.K, with_clouds=False)
    ref = pose_metrics(ts, p["R"].astype(np.float64), p["T"].astype(np.float64), -p["sigma_R"], -p["sigma_T"],
                       True, EvalConfig())
    assert rows[0]["e_R"] == pytest.approx(ref["e_R"]) and rows[0]["e_C"] == pytest.approx(ref["e_C"])
    assert all(np.isfinite(r["e_R"]) for r in rows)


def test_masks_are_required():
    ts = _testset()
    ts.masks = None
    with pytest.raises(ValueError, match="masks"):
        edited_images(ts, "grey background")


def test_training_intrinsics_resample_the_same_rays():
    ts = _testset()
    same, K = edited_images(ts, "training intrinsics", K_train=ts.K[0])
    np.testing.assert_array_equal(same, ts.images)  # identity homography
    Kt = intrinsics_matrix(35.0, 35.0, 39.5, 29.5)  # half the focal: the image shrinks about the centre
    out, K = edited_images(ts, "training intrinsics", K_train=Kt)
    np.testing.assert_array_equal(K, np.repeat(Kt[None], len(ts), 0))
    for u, v in [(39.5 + 20, 29.5 + 10), (39.5 - 30, 29.5 - 20)]:
        a, b = 39.5 + (u - 39.5) / 2, 29.5 + (v - 29.5) / 2
        np.testing.assert_allclose(out[:, int(b), int(a)], ts.images[:, int(v), int(u)], atol=40)
    assert len(np.unique(out[:, 0, 0], axis=0)) == 1  # uncovered border: one fill colour
    with pytest.raises(ValueError, match="K_train"):
        edited_images(ts, "training intrinsics")


def _boxed_views(azimuth_deg: np.ndarray, name: str) -> EvalTestSet:
    """Views turning about the vertical whose mask box widens with the azimuth (0-180 deg) and
    nothing else: the box alone tells the pose."""
    n = len(azimuth_deg)
    masks = np.zeros((n, H, W), bool)
    for i, a in enumerate(azimuth_deg):
        w = int(round(10 + 60 * a / 180))
        masks[i, 20:40, (W - w) // 2:(W - w) // 2 + w] = True
    R = Rotation.from_euler("y", np.asarray(azimuth_deg)[:, None], degrees=True).as_matrix()
    T = np.tile([0.0, 0.0, 4.0], (n, 1))
    fit = np.arange(n) % 2 == 0
    return EvalTestSet(name=name, images=np.zeros((n, H, W, 3), np.uint8),
                       K=np.repeat(intrinsics_matrix(70.0, 70.0, 39.5, 29.5)[None], n, 0), R=R, T=T, fit=fit,
                       test=~fit, instance=np.zeros(n, int), masks=masks, group=np.zeros(n, int))


def test_box_only_answer_reads_the_pose_from_the_box_and_nothing_else():
    ref = _boxed_views(np.linspace(0, 180, 61), "reference")  # 3 deg apart, 1 px of width per deg
    az = np.random.default_rng(0).uniform(0, 180, 20)
    ts = _boxed_views(az, "single-image")
    R, T = box_only_poses(ts, ref)
    # the nearest box is the nearest azimuth, to half a reference step plus a pixel's rounding
    assert np.rad2deg(geodesic_angle(R, ts.R)).max() < 1.5 + 3.0
    np.testing.assert_allclose(T, ts.T)
    e_R = absolute_errors(ts, R, T, metric=True)[0]
    assert np.median(e_R) < 3.0
    # the same box in every image: one answer for all, whatever the images' true poses
    same = dataclasses.replace(ts, masks=np.repeat(ts.masks[:1], len(ts), 0))
    R1, _ = box_only_poses(same, ref)
    np.testing.assert_array_equal(R1, np.repeat(R1[:1], len(ts), 0))
    with pytest.raises(ValueError, match="need object masks"):
        box_only_poses(dataclasses.replace(ts, masks=None), ref)
