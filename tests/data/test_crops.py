"""Object boxes, crops and masks from the reconstruction alone (vpdr.data.crops), against the
generator's true masks."""

from __future__ import annotations

import numpy as np
import pytest

import vpdr.synth.testset as testset
from vpdr.data import crops
from vpdr.data.crops import (
    ObjectCloud,
    box_iou,
    cloud_boxes,
    composite,
    crop_frame,
    crop_reach,
    expand_box,
    mask_box,
    object_mask,
    random_texture,
    training_crop_box,
)
from vpdr.geometry import depth_to_points, intrinsics_matrix, invert_pose, project, transform_points
from vpdr.io import open_store
from vpdr.reconstruct.fuse import read_ply

# Measured on the fixture (10 frames, 120x160; median / worst frame): cloud boxes vs true mask
# boxes 0.873 / 0.830 (car) and 0.890 / 0.851 (chair) with the generator's cloud, 0.855 / 0.809 and
# 0.817 / 0.755 with the fused one (it lacks the lowest part, cut with the ground plane); object
# masks vs true masks 0.974 / 0.960 and 0.980 / 0.974 (generator's cloud), 0.879 / 0.832 and
# 0.880 / 0.855 (fused; surfaces seen only at grazing angles are missing from it).
BOX_IOU = {"gt_cloud": (0.85, 0.80), "fused_cloud": (0.78, 0.72)}  # (median, worst frame) lower bounds
MASK_IOU = {"gt_cloud": (0.95, 0.93), "fused_cloud": (0.84, 0.80)}


def _arrays(store):
    st = open_store(store)
    return {k: st[k][...] for k in ("images", "K", "R", "T", "D", "D_conf", "masks")}


def test_the_test_set_crops_are_the_same_functions():
    assert testset.crop_box is crops.crop_box and testset.crop_and_resize is crops.crop_and_resize


@pytest.mark.parametrize("cloud", ["gt_cloud", "fused_cloud"])
@pytest.mark.parametrize("category", ["car", "chair"])
def test_cloud_boxes_match_the_true_mask_boxes(object_stores, category, cloud):
    d = object_stores[category]
    a = _arrays(d["store"])
    boxes = cloud_boxes(read_ply(d[cloud]), a["K"], a["R"], a["T"], a["masks"].shape[1:], clip=True)
    iou = box_iou(boxes, np.array([mask_box(m) for m in a["masks"]]))
    med, worst = BOX_IOU[cloud]
    assert np.median(iou) > med and iou.min() > worst, iou


def test_cloud_boxes_ignore_points_behind_the_camera():
    K = intrinsics_matrix(100.0, 100.0, 49.5, 39.5)[None]
    R, T = np.eye(3)[None], np.zeros((1, 3))
    front = np.array([[x, y, 5.0] for x in (-1.0, 1.0) for y in (-0.5, 0.5)] * 10)
    behind = front * np.array([3.0, 3.0, -1.0])  # would project far outside, mirrored
    b = cloud_boxes(np.concatenate([front, behind]), K, R, T, (80, 100), percentiles=(0, 100))
    np.testing.assert_allclose(b[0], [49.5 - 20 - 0.5, 39.5 - 10 - 0.5, 49.5 + 20 + 0.5, 39.5 + 10 + 0.5])
    assert np.isnan(cloud_boxes(behind, K, R, T, (80, 100))).all()  # nothing in front: NaN
    with pytest.raises(ValueError, match=r"expected points \(P, 3\)"):
        cloud_boxes(front[:, :2], K, R, T, (80, 100))
    with pytest.raises(ValueError, match="expected K"):
        cloud_boxes(front, K[0], R, T, (80, 100))


def test_a_point_lands_on_the_same_pixel_through_the_crop_K(object_stores):
    a = _arrays(object_stores["car"]["store"])
    f = 3
    K, R, T, H, W = a["K"][f], a["R"][f], a["T"][f], *a["images"].shape[1:3]
    box = training_crop_box(mask_box(a["masks"][f]), 1.1, 0.75, np.random.default_rng(0), 0.1, 0.05)
    out_hw = (96, 128)
    # the pixel centres of a few object pixels, back-projected with the true depth, as 3D points
    vs, us = np.nonzero(a["masks"][f] & (a["D"][f] > 0))
    pick = np.random.default_rng(1).choice(len(us), 20, replace=False)
    X = depth_to_points(a["D"][f].astype(np.float64), K)[vs[pick], us[pick]]
    for v, u, x in zip(vs[pick], us[pick], X, strict=True):
        marker = np.zeros((H, W), np.float32)
        marker[v, u] = 1.0
        c = crop_frame(a["images"][f], K, box, out_hw, depth=marker)
        uv_crop, _ = project(c["K"], x[None])
        s = out_hw[1] / (box[2] - box[0])
        # the analytic map of a crop: u' = s (u - x0) - 0.5
        np.testing.assert_allclose(uv_crop[0], [s * (u - box[0]) - 0.5, s * (v - box[1]) - 0.5], atol=1e-6)
        # and the pixels the crop took from that source pixel (nearest) surround it
        ys, xs = np.nonzero(c["depth"])
        if len(xs):  # a shrinking crop may skip the pixel altogether
            assert np.abs(xs - uv_crop[0, 0]).max() <= max(s, 1) / 2 + 0.5
            assert np.abs(ys - uv_crop[0, 1]).max() <= max(s, 1) / 2 + 0.5
    # the same points from the world frame: the crop's K with the frame's own, unchanged pose
    uv, _ = project(c["K"], transform_points(R, T, transform_points(*invert_pose(R, T), X)))
    np.testing.assert_allclose(uv[:, 0], s * (us[pick] - box[0]) - 0.5, atol=1e-6)


def test_training_crop_box_margin_aspect_and_jitter():
    box = np.array([10.0, 20.0, 110.0, 60.0])  # 100 x 40
    c = training_crop_box(box, 1.1, 0.75)
    np.testing.assert_allclose(c, expand_box(box, 1.1, 0.75))
    np.testing.assert_allclose([c[2] - c[0], c[3] - c[1]], [110.0, 82.5])
    draws = [training_crop_box(box, 1.1, 0.75, np.random.default_rng(k), 0.2, 0.1) for k in range(200)]
    w = np.array([d[2] - d[0] for d in draws])
    h = np.array([d[3] - d[1] for d in draws])
    np.testing.assert_allclose(h / w, 0.75)
    assert w.min() >= 110 / 1.2 - 1e-9 and w.max() <= 110 * 1.2 + 1e-9 and w.std() > 5
    shift = np.array([(d[0] + d[2]) / 2 - 60 for d in draws]) / w
    assert np.abs(shift).max() <= 0.1 + 1e-9 and shift.std() > 0.02
    again = training_crop_box(box, 1.1, 0.75, np.random.default_rng(7), 0.2, 0.1)
    np.testing.assert_array_equal(again, draws[7])


def test_a_crop_of_the_reach_equals_the_crop_of_the_whole_frame(object_stores):
    a = _arrays(object_stores["chair"]["store"])
    f = 5
    image, K, D = a["images"][f], a["K"][f], a["D"][f]
    box = mask_box(a["masks"][f])
    x0, y0, x1, y1 = crop_reach(box, 1.1, 0.75, 0.2, 0.1, 64, image.shape[:2])
    assert 0 <= x0 < x1 <= image.shape[1] and 0 <= y0 < y1 <= image.shape[0]
    # a small object's reach is a small part of the frame: centre (40, 37.5) +- (22 x 16.5 crop x 1.2
    # x (0.5 + 0.1) + 2 px of bilinear taps; no blur when enlarging), the ends exclusive
    assert crop_reach(np.array([30.0, 30.0, 50.0, 45.0]), 1.1, 0.75, 0.2, 0.1, 64, (120, 160)) == (22, 23, 59, 53)
    for k in range(10):
        c = training_crop_box(box, 1.1, 0.75, np.random.default_rng(k), 0.2, 0.1)
        full = crop_frame(image, K, c, (48, 64), depth=D)
        part = crop_frame(np.ascontiguousarray(image[y0:y1, x0:x1]), K - np.array([[0, 0, x0], [0, 0, y0], [0, 0, 0]]),
                          c - [x0, y0, x0, y0], (48, 64), depth=np.ascontiguousarray(D[y0:y1, x0:x1]))
        np.testing.assert_allclose(part["K"], full["K"], atol=1e-9)
        diff = np.abs(part["image"].astype(int) - full["image"].astype(int))
        assert diff.max() <= 1 and (diff == 0).mean() > 0.99  # the affine map's rounding only
        assert (part["depth"] == full["depth"]).mean() > 0.99


def test_crop_pixels_outside_the_image_carry_no_depth():
    rng = np.random.default_rng(0)
    image = rng.integers(0, 255, (40, 60, 3), dtype=np.uint8)
    K = intrinsics_matrix(50.0, 50.0, 29.5, 19.5)
    box = np.array([-30.5, -10.5, 29.5, 34.5])  # the left half and the top lie outside
    c = crop_frame(image, K, box, (45, 60), depth=np.full((40, 60), 2.0, np.float32),
                   conf=np.ones((40, 60), np.float32), mask=np.ones((40, 60), bool))
    assert not c["inside"][:, :29].any() and c["inside"][11:, 31:].all()
    for k in ("depth", "conf"):
        assert (c[k][~c["inside"]] == 0).all() and (c[k][c["inside"]] > 0).all()
    assert (c["mask"] == c["inside"]).all()
    np.testing.assert_array_equal(c["image"][20, 0], image[10, 0])  # edges repeat (as the test crops)


@pytest.mark.parametrize("cloud", ["gt_cloud", "fused_cloud"])
@pytest.mark.parametrize("category", ["car", "chair"])
def test_object_mask_matches_the_true_mask(object_stores, category, cloud):
    d = object_stores[category]
    a = _arrays(d["store"])
    obj = ObjectCloud.from_points(read_ply(d[cloud]))
    iou = []
    for f in range(len(a["K"])):
        m = object_mask(a["D"][f], a["D_conf"][f], a["K"][f], a["R"][f], a["T"][f], obj)
        t = a["masks"][f]
        iou.append((m & t).sum() / (m | t).sum())
    med, worst = MASK_IOU[cloud]
    assert np.median(iou) > med and min(iou) > worst, iou


def test_object_mask_stride_costs_little_accuracy(object_stores):
    d = object_stores["chair"]
    a = _arrays(d["store"])
    obj = ObjectCloud.from_points(read_ply(d["gt_cloud"]))
    f = 2
    args = (a["D"][f], a["D_conf"][f], a["K"][f], a["R"][f], a["T"][f], obj)
    m1, m2 = object_mask(*args), object_mask(*args, stride=2)
    assert (m1 & m2).sum() / (m1 | m2).sum() > 0.95  # measured 0.968 (thin chair legs at 120x160)
    with pytest.raises(ValueError, match="stride"):
        object_mask(*args, stride=0)


def test_composite_keeps_object_pixels_and_replaces_the_rest():
    rng = np.random.default_rng(3)
    image = rng.integers(0, 255, (30, 40, 3), dtype=np.uint8)
    mask = rng.uniform(size=(30, 40)) < 0.4
    bg = random_texture(rng, 30, 40)
    out = composite(image, mask, bg)
    np.testing.assert_array_equal(out[mask], image[mask])
    np.testing.assert_array_equal(out[~mask], bg[~mask])
    assert bg.dtype == np.uint8 and bg.shape == (30, 40, 3) and bg.std() > 10
    np.testing.assert_array_equal(random_texture(np.random.default_rng(5), 30, 40),
                                  random_texture(np.random.default_rng(5), 30, 40))
    with pytest.raises(ValueError, match="composite"):
        composite(image, mask[:-1], bg)
