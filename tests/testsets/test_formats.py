"""Folder test sets in the three formats, on a generated synthetic test set: the plain reader reads
it as the synthetic loader does, CO3D and Pascal3D+ round-trip its cameras, and bad annotations are
named (file and image) while the other images are still read."""

from __future__ import annotations

import gzip
import json
import shutil

import cv2
import numpy as np
import pytest

from vpdr.evaluate.testsets import load_folder_testset, load_single_image
from vpdr.synth import SynthConfig, generate_testset
from vpdr.testsets import detect_format, read_testset, write_testset
from vpdr.testsets.pascal3d import nearest_pascal3d_cameras

N_IMAGES = 6


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    d = tmp_path_factory.mktemp("synth") / "testset"
    cfg = SynthConfig(height=60, width=80, n_frames=(6, 6), max_step_deg=0.0, gt_points=1500, n_clutter=3,
                      test_instances=2, test_render_height=120, test_render_width=160)
    generate_testset("car", d, cfg, seed=3, n_images=N_IMAGES)
    return d


def _same(a, b, atol):
    assert len(a) == len(b) and not b.errors
    assert np.array_equal(a.images, b.images) and np.array_equal(a.masks, b.masks)
    for k in ("K", "R", "T"):
        np.testing.assert_allclose(getattr(b, k), getattr(a, k), atol=atol, rtol=0, err_msg=k)
    assert np.array_equal(a.fit, b.fit) and np.array_equal(a.instance, b.instance)


def test_plain_reads_the_synthetic_test_set_as_its_own_loader(synthetic):
    assert detect_format(synthetic) == "plain"
    a = load_single_image(synthetic)
    b = load_folder_testset(synthetic, size=a.images.shape[1:3])
    _same(a, b, atol=0.0)
    assert all(np.array_equal(x, y) for x, y in zip(a.clouds, b.clouds, strict=False))
    assert b.fit.sum() == N_IMAGES // 2 and b.name == "single-image"


@pytest.mark.parametrize("ndc", ["ndc_isotropic", "ndc_norm_image_bounds"])
def test_co3d_round_trip(synthetic, tmp_path, ndc):
    a = load_single_image(synthetic)
    write_testset(read_testset(synthetic), tmp_path / "car", "co3d", "car", intrinsics_format=ndc)
    assert detect_format(tmp_path / "car") == "co3d"
    with gzip.open(tmp_path / "car" / "frame_annotations.jgz", "rt") as f:
        frames = json.load(f)
    assert {f["viewpoint"]["intrinsics_format"] for f in frames} == {ndc}
    assert frames[0]["image"]["path"].startswith("car/")  # relative to the dataset root, as CO3D's
    b = load_folder_testset(tmp_path / "car", size=a.images.shape[1:3])
    _same(a, b, atol=1e-6)
    assert [len(c) for c in b.clouds[:-1]] == [len(c) for c in a.clouds]
    # moved on its own (no dataset root above it), the category folder still resolves its paths
    shutil.move(tmp_path / "car", tmp_path / "moved")
    _same(a, load_folder_testset(tmp_path / "moved", size=a.images.shape[1:3]), atol=1e-6)


def test_pascal3d_round_trip(synthetic, tmp_path):
    fts = read_testset(synthetic)
    # the synthetic cameras do not look at the model's origin exactly: Pascal3D+ holds their nearest
    # viewpoints (same camera centre, origin at the same pixel), which then round-trip
    info = write_testset(fts, tmp_path / "raw", "pascal3d", "car")
    assert 0.1 < info["max_axis_offset_deg"] < 10.0
    snapped = nearest_pascal3d_cameras(fts)
    for r, s in zip(fts.images, snapped.images, strict=True):
        np.testing.assert_allclose(-s.R.T @ s.T, -r.R.T @ r.T, atol=1e-9)
    assert write_testset(snapped, tmp_path / "p3d", "pascal3d", "car")["max_axis_offset_deg"] < 1e-6
    write_testset(snapped, tmp_path / "plain", "plain", "car")
    assert detect_format(tmp_path / "p3d") == "pascal3d"
    a = load_folder_testset(tmp_path / "plain", size=(96, 128))
    b = load_folder_testset(tmp_path / "p3d", size=(96, 128), category="car")
    assert not a.errors
    assert np.array_equal(a.images, b.images)  # whole-image boxes: used as they are
    for k in ("K", "R", "T"):
        np.testing.assert_allclose(getattr(b, k), getattr(a, k), atol=1e-6, rtol=0, err_msg=k)
    assert all(len(c) == 10000 for c in b.clouds[:-1])  # CAD surface samples


def test_boxes_are_cut_with_the_margin_and_k_follows(synthetic, tmp_path):
    fts = read_testset(synthetic)
    H, W = cv2.imread(str(fts.images[0].image)).shape[:2]
    box = np.array([20.0, 15.0, 80.0, 55.0])  # 60 x 40 pixels around (50, 35)
    fts.images = [type(r)(**{**vars(r), "box": box}) for r in fts.images]
    write_testset(fts, tmp_path / "boxed", "plain", "car")
    ts = load_folder_testset(tmp_path / "boxed", size=(48, 64), margin=1.2)
    # 60 x 1.2 = 72 wide, 54 high: widened to 72 x 54 (aspect 0.75), scale 64 / 72
    s = 64 / 72
    x0, y0 = 50 - 36, 35 - 27
    K = fts.images[0].K
    np.testing.assert_allclose(ts.K[0, 0, 0], s * K[0, 0])
    np.testing.assert_allclose(ts.K[0, :2, 2], s * (K[:2, 2] - [x0, y0]) - 0.5, atol=1e-9)  # edges stay edges
    assert ts.images.shape == (N_IMAGES, 48, 64, 3) and (H, W) != (48, 64)


def test_bad_annotations_are_named_and_the_rest_is_read(synthetic, tmp_path):
    d = tmp_path / "bad"
    shutil.copytree(synthetic, d)
    ann = json.loads((d / "annotations.json").read_text())
    imgs = ann["images"]
    good = dict(imgs[0])
    imgs[1]["file"] = "images/missing.png"                                 # missing file
    imgs[2]["K"] = [[1.0, 0.0], [0.0, 1.0]]                                # wrong shape
    imgs[3]["R"] = (2.0 * np.asarray(imgs[3]["R"])).tolist()               # not a rotation
    imgs[4]["box"] = [100.0, 10.0, 900.0, 50.0]                            # outside the image
    imgs.append({k: v for k, v in good.items() if k != "T"})               # missing key
    cv2.imwrite(str(d / "masks" / "000005.png"), np.zeros((10, 10), np.uint8))  # mask of another size
    (d / "annotations.json").write_text(json.dumps(ann))
    ts = load_folder_testset(d, size=(96, 128))
    assert len(ts) == 1 and ts.errors
    why = {e.split(": image ")[1].split(":")[0]: e for e in ts.errors}
    assert set(why) == {"images/missing.png", "images/000002.png", "images/000003.png", "images/000004.png",
                        "images/000000.png", "images/000005.png"}
    for e in ts.errors:
        assert str(d / "annotations.json") in e
    assert "unreadable image" in why["images/missing.png"]
    assert "K: expected shape (3, 3)" in why["images/000002.png"]
    assert "R is not a rotation" in why["images/000003.png"]
    assert "outside the 128x96 image" in why["images/000004.png"]
    assert "missing T" in why["images/000000.png"]
    assert "mask of 10x10 pixels" in why["images/000005.png"]
    np.testing.assert_allclose(ts.R[0], good["R"])


def test_co3d_frames_without_a_box_are_cut_around_their_mask(synthetic, tmp_path):
    from vpdr.data.crops import expand_box, mask_box

    fts = read_testset(synthetic)
    write_testset(fts, tmp_path / "car", "co3d", "car")
    path = tmp_path / "car" / "frame_annotations.jgz"
    with gzip.open(path, "rt") as f:
        frames = json.load(f)
    for f in frames:
        del f["mask"]["bounding_box_xywh"]  # as CO3D's own files: the mask only
    del frames[2]["viewpoint"]
    with gzip.open(path, "wt") as f:
        json.dump(frames, f)
    ts = load_folder_testset(tmp_path / "car", size=(48, 64), margin=1.1)
    assert len(ts) == N_IMAGES - 1
    assert len(ts.errors) == 1 and str(path) in ts.errors[0] and "no viewpoint" in ts.errors[0]
    assert f"image {frames[2]['sequence_name']}/{frames[2]['frame_number']}" in ts.errors[0]
    m = cv2.imread(str(fts.images[0].mask), cv2.IMREAD_GRAYSCALE) > 127
    cut = expand_box(mask_box(m), 1.1, 48 / 64)
    s = 64 / (cut[2] - cut[0])
    np.testing.assert_allclose(ts.K[0, :2, 2], s * (fts.images[0].K[:2, 2] - cut[:2]) - 0.5, atol=1e-9)


def test_unknown_format_names_the_folder_and_the_formats(tmp_path):
    with pytest.raises(ValueError, match="unknown test-set format.*annotations.json.*Pascal3D.*CO3D"):
        detect_format(tmp_path)
