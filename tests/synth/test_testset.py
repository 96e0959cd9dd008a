"""Single-image test set: crops, K_std poses by PnP, unseen instances."""

from __future__ import annotations

import json

import cv2
import numpy as np
import open3d as o3d
import pytest
from conftest import tiny_config

from vpdr.geometry import geodesic_angle, project, transform_points
from vpdr.io import sequence as seqio
from vpdr.synth import generate_testset
from vpdr.synth.generate import make_instance_for
from vpdr.synth.testset import crop_and_resize, pose_for_intrinsics


@pytest.fixture(scope="module")
def testset(tmp_path_factory):
    out = {}
    for cat in ("car", "chair"):
        d = tmp_path_factory.mktemp("ts") / cat
        generate_testset(cat, d, tiny_config(gt_points=2000), seed=3, n_images=6)
        out[cat] = d
    return out


@pytest.mark.parametrize("cat", ["car", "chair"])
def test_pnp_pose_reprojects_vertices_into_the_crop(testset, cat):
    d = testset[cat]
    cfg = tiny_config()
    ann = json.loads((d / "annotations.json").read_text())
    assert len(ann["images"]) == 6 and ann["image_size"] == [cfg.test_height, cfg.test_width]
    errs = []
    for r in ann["images"]:
        img = seqio.read_rgb(d / r["file"])
        assert img.shape == (cfg.test_height, cfg.test_width, 3)
        V = np.asarray(o3d.io.read_triangle_mesh(str(d / "instances" / r["instance"] / seqio.MESH)).vertices)
        K, R, T = (np.array(r[k]) for k in ("K", "R", "T"))
        np.testing.assert_allclose(K, ann["K_std"])
        assert K[0, 2] == (cfg.test_width - 1) / 2 and K[0, 0] == cfg.test_focal
        uv, z = project(K, transform_points(R, T, V))
        uv_true, _ = project(
            np.array(r["K_crop"]), transform_points(np.array(r["R_true"]), np.array(r["T_true"]), V)
        )
        e = np.linalg.norm(uv - uv_true, axis=1)
        assert np.sqrt(np.mean(e**2)) == pytest.approx(r["pnp_reproj_err_px"], rel=1e-6)
        errs.append(r["pnp_reproj_err_px"])
        assert np.all(z > 0)
        # the object's mask in the crop lies where the K_std pose puts the mesh
        m = cv2.imread(str(d / r["mask"]), cv2.IMREAD_GRAYSCALE) > 0
        vs, us = np.nonzero(m)
        assert us.min() >= uv[:, 0].min() - 2 and us.max() <= uv[:, 0].max() + 2
        assert vs.min() >= uv[:, 1].min() - 2 and vs.max() <= uv[:, 1].max() + 2
        # the crop is around the object: margins on both sides
        assert (
            0 < us.min() and us.max() < cfg.test_width - 1 or 0 < vs.min() and vs.max() < cfg.test_height - 1
        )
    assert np.median(errs) < 1.0 and np.max(errs) < 3.0


def test_pnp_recovers_exact_pose_when_intrinsics_match(rng):
    inst = make_instance_for("car", "test", 0, 0)
    from vpdr.synth.testset import standard_intrinsics

    K = standard_intrinsics(tiny_config())
    from vpdr.geometry import look_at

    R, T = look_at(np.array([6.0, 3.0, 2.5]), inst.centre)
    uv, _ = project(K, transform_points(R, T, inst.vertices))
    R2, T2, err = pose_for_intrinsics(inst.vertices, uv, K)
    assert err.max() < 1e-6
    assert geodesic_angle(R, R2) < 1e-8 and np.abs(T - T2).max() < 1e-7


def test_crop_intrinsics_are_exact(rng):
    """A point drawn into the full image lands at K_crop's projection in the crop."""
    H, W = 120, 160
    K = np.array([[150.0, 0, 79.5], [0, 150.0, 59.5], [0, 0, 1]])
    img = np.zeros((H, W), np.uint8)
    img[40, 100] = 255  # pixel centre (u, v) = (100, 40)
    box = np.array([70.3, 20.1, 130.3, 65.1])  # 60 x 45 (3:4)
    crop, K_crop = crop_and_resize(img, box, (90, 120), K, nearest=False)
    X = np.linalg.inv(K) @ np.array([100.0, 40.0, 1.0])
    u_c, v_c = (K_crop @ X)[:2] / (K_crop @ X)[2]
    vv, uu = np.unravel_index(np.argmax(crop), crop.shape)
    # the blob of the resized pixel peaks at the predicted position (2x upscale, bilinear)
    w = crop.astype(float)
    assert (
        np.hypot(
            (w * np.arange(120)).sum() / w.sum() - u_c, (w * np.arange(90)[:, None]).sum() / w.sum() - v_c
        )
        < 0.05
    )
    assert abs(uu - u_c) <= 1 and abs(vv - v_c) <= 1


def test_test_instances_are_unseen(testset):
    ann = json.loads((testset["car"] / "annotations.json").read_text())
    train = [make_instance_for("car", "train", i, 3).params for i in range(20)]
    for meta in ann["instances"].values():
        assert all(meta["shape_params"] != p for p in train)
    assert len({json.dumps(m["shape_params"]) for m in ann["instances"].values()}) == len(ann["instances"])
