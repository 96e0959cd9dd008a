"""Farther views of a training frame's object (vpdr.data.dolly): against the generator's render from
the moved camera, and through the loader against the object's true surface."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vpdr.data import DataConfig, PairBatches
from vpdr.data.crops import crop_frame, mask_box, training_crop_box
from vpdr.data.dolly import dolly_crop
from vpdr.io import open_store
from vpdr.synth import SynthConfig
from vpdr.synth.generate import intrinsics_from_fov, make_instance_for, make_rng
from vpdr.synth.path import walkaround
from vpdr.synth.scene import build_scene

OUT = (96, 128)


@pytest.fixture(scope="module")
def scenes():
    """{category: (scene, instance, path, K)}: one generator scene per category, 240x320 frames."""
    cfg = SynthConfig(height=240, width=320)
    out = {}
    for cat in ("car", "chair"):
        inst = make_instance_for(cat, "train", 0, 0)
        path = walkaround(make_rng(0, cat, "train", 0, "path"), cfg, inst.centre, inst.size)
        scene = build_scene(inst, cfg, make_rng(0, cat, "train", 0, "scene"), path["radius_mean"],
                            float(path["eye"][:, 2].max()))
        out[cat] = (scene, inst, path, intrinsics_from_fov(320, 240, cfg.fov_deg))
    return out


# Measured (frames 0 and 7, factors 1.5 and 2): object-mask IoU with the render from the moved camera
# 0.957-0.964 (car), 0.866-0.927 (chair: thin legs); mean |RGB| difference on the object 9.7-10.4
# (car) and 10.2-14.8 (chair) grey levels, the same as a plain crop against a render at the original
# distance (9.5-15.3: resampling), against 19.9-25.5 for the plain crop at the new distance; depth
# relative error median < 0.001.
MIN_IOU = {"car": 0.93, "chair": 0.83}


@pytest.mark.parametrize("category", ["car", "chair"])
@pytest.mark.parametrize("factor", [1.5, 2.0])
def test_farther_view_matches_the_render_from_the_moved_camera(scenes, category, factor):
    scene, inst, path, K = scenes[category]
    for i in (0, 7):
        R, T = path["R"][i], path["T"][i]
        fr = scene.render(K, R, T, 240, 320)
        box = training_crop_box(mask_box(fr["mask"]), 1.1, OUT[0] / OUT[1])
        d = dolly_crop(fr["rgb"], K, box, OUT, factor, R @ inst.centre + T, fr["depth"],
                       np.ones_like(fr["depth"]), fr["mask"])
        assert np.allclose(d["dT"], (factor - 1) * (R @ inst.centre + T))
        ref = scene.render(d["K"], R, T + d["dT"], *OUT)  # the moved camera, the crop's intrinsics
        near = scene.render(crop_frame(fr["rgb"], K, box, OUT)["K"], R, T, *OUT)
        iou = (ref["mask"] & d["mask"]).sum() / (ref["mask"] | d["mask"]).sum()
        assert iou > MIN_IOU[category], (i, iou)
        obj = ref["mask"]
        err = np.abs(ref["rgb"].astype(float) - d["image"]).mean(-1)[obj].mean()
        plain = np.abs(ref["rgb"].astype(float) - crop_frame(fr["rgb"], K, box, OUT)["image"]).mean(-1)[obj].mean()
        resample = np.abs(near["rgb"].astype(float) - crop_frame(fr["rgb"], K, box, OUT)["image"]).mean(-1)
        assert err < resample[near["mask"]].mean() + 2.0 and err < 0.7 * plain, (i, err, plain)
        both = obj & d["mask"] & (d["depth"] > 0)
        assert np.median(np.abs(d["depth"][both] / ref["depth"][both] - 1)) < 0.005


def test_factor_one_is_the_plain_crop(scenes):
    scene, inst, path, K = scenes["car"]
    R, T = path["R"][3], path["T"][3]
    fr = scene.render(K, R, T, 240, 320)
    box = training_crop_box(mask_box(fr["mask"]), 1.1, 0.75)
    d = dolly_crop(fr["rgb"], K, box, OUT, 1.0, R @ inst.centre + T, fr["depth"], np.ones_like(fr["depth"]),
                   fr["mask"])
    c = crop_frame(fr["rgb"], K, box, OUT, fr["depth"], mask=fr["mask"])
    assert np.allclose(d["K"], c["K"], atol=1e-6) and np.all(d["dT"] == 0)
    # the two differ only by the resampling of the larger source view (bilinear, anti-aliased)
    assert np.abs(d["image"].astype(float) - c["image"]).mean() < 2.0
    assert (d["mask"] == c["mask"]).mean() > 0.98


def test_bad_arguments_are_refused():
    img, depth = np.zeros((20, 20, 3), np.uint8), np.ones((20, 20), np.float32)
    K = np.array([[20.0, 0, 9.5], [0, 20.0, 9.5], [0, 0, 1]])
    with pytest.raises(ValueError, match="factor"):
        dolly_crop(img, K, np.array([2.0, 2, 18, 17]), (12, 16), 0.5, np.array([0, 0, 1.0]), depth, depth)
    with pytest.raises(ValueError, match="in front"):
        dolly_crop(img, K, np.array([2.0, 2, 18, 17]), (12, 16), 1.5, np.array([0, 0, -1.0]), depth, depth)


# --- through the loader (DataConfig.dolly_probability) ---------------------------------------------

CROP = dict(height=48, width=64, batch_size=6, object_crop=True)


def test_dolly_off_leaves_batches_bitwise_unchanged(object_data):
    stores, clouds = object_data
    a = PairBatches(stores, DataConfig(**CROP, background_flat=0.5), seed=2, n_steps=3, clouds=clouds)[1]
    b = PairBatches(stores, DataConfig(**CROP, background_flat=0.5, dolly_range=(1.5, 3.0)), seed=2, n_steps=3,
                    clouds=clouds)[1]
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_farther_views_in_batches_are_consistent_with_the_true_surface(object_data, object_stores):
    """Every frame moved back (probability 1): its depth, back-projected with the batch's K and moved
    with the batch's pose, lands on the object's true surface; the camera moved along the ray to the
    object's centre by a factor in dolly_range."""
    from vpdr.data.crops import ObjectCloud
    from vpdr.geometry import camera_centre, depth_to_points, invert_pose, transform_points
    from vpdr.reconstruct.fuse import read_ply

    stores, clouds = object_data
    # background_flat ~ 0: the loader computes the object mask (and keeps the background)
    cfg = DataConfig(**CROP, dolly_probability=1.0, dolly_range=(1.4, 2.0), background_flat=1e-9)
    ds = PairBatches(stores, cfg, seed=5, n_steps=2, clouds=clouds)
    b = ds[1]
    again = PairBatches(stores, cfg, seed=5, n_steps=2, clouds=clouds)[1]
    assert all(torch.equal(b[k], again[k]) for k in b)
    for i in range(6):
        si = int(b["seq"][i])
        cat = ("car", "chair")[si]
        obj = ObjectCloud.from_points(read_ply(object_stores[cat]["gt_cloud"]))
        st = open_store(stores[si])
        centre = np.median(read_ply(clouds[si]), axis=0)
        for j in range(2):
            f = int(b["frame"][i, j])
            x = ds.frame_arrays(si, f, ds.draw_rng(1, i, j))
            assert np.array_equal(x["image"], (b["image"][i, j].permute(1, 2, 0).numpy() * 255).round())
            R, T = b["R"][i, j].double(), b["T"][i, j].double()
            assert torch.allclose(R, torch.from_numpy(st["R"][f]), atol=1e-6)
            C_old, C_new = camera_centre(st["R"][f], st["T"][f]), camera_centre(R.numpy(), T.numpy())
            factor = np.linalg.norm(C_new - centre) / np.linalg.norm(C_old - centre)
            assert 1.4 - 1e-4 < factor < 2.0 + 1e-4
            cosang = np.dot(C_new - centre, C_old - centre) / np.linalg.norm(C_new - centre) / np.linalg.norm(
                C_old - centre)
            assert cosang > 1 - 1e-9
            on = torch.from_numpy(x["mask"]) & (b["conf"][i, j] > 0)
            assert on.float().mean() > 0.2
            X = depth_to_points(b["depth"][i, j].double(), b["K"][i, j].double())[on]
            d, _ = obj.tree.query(transform_points(*invert_pose(R, T), X).numpy())
            # measured: median 0.6-0.9%, 90th percentile 1.1-1.6% of the object's size (4000 GT samples)
            assert np.median(d) < 0.02 * obj.size and np.percentile(d, 90) < 0.05 * obj.size, (i, j)


def test_dolly_settings_are_checked(object_data):
    stores, clouds = object_data
    with pytest.raises(ValueError, match="needs object_crop"):
        PairBatches(stores, DataConfig(height=48, width=64, dolly_probability=0.5), seed=0, n_steps=1,
                    clouds=clouds)
    with pytest.raises(ValueError, match="dolly_range"):
        PairBatches(stores, DataConfig(**CROP, dolly_probability=0.5, dolly_range=(0.5, 2.0)), seed=0, n_steps=1,
                    clouds=clouds)
