"""Pascal3D+ viewpoints as pinhole cameras: a CAD model projected with the converted (K, R, T) lands
on the keypoints and box of a record made with the toolbox's own projection (``project_3d.m``,
:mod:`pascal3d_toolbox`) and written with scipy.io.savemat, as the reader reads it."""

from __future__ import annotations

import cv2
import numpy as np
import open3d as o3d
import pytest
import scipy.io
from pascal3d_toolbox import toolbox_project

from vpdr.geometry import project, transform_points
from vpdr.geometry.benchmark_cameras import (
    box_matlab_to_edges,
    opencv_to_pascal3d_viewpoint,
    pascal3d_azimuth,
    pascal3d_viewpoint_to_opencv,
)
from vpdr.synth.generate import make_instance_for
from vpdr.testsets import detect_format, read_testset

VIEWS = [
    dict(azimuth=30.0, elevation=15.0, theta=5.0, distance=5.5, focal=1.0, viewport=3000.0, px=250.3, py=180.7),
    dict(azimuth=200.0, elevation=-10.0, theta=-12.0, distance=4.0, focal=1.0, viewport=3000.0, px=120.0, py=90.0),
    dict(azimuth=359.5, elevation=60.0, theta=0.0, distance=9.0, focal=0.5, viewport=2000.0, px=400.0, py=300.0),
]


@pytest.mark.parametrize("vp", VIEWS)
def test_converted_camera_projects_like_the_toolbox(vp):
    X = np.random.default_rng(0).uniform(-1.0, 1.0, (50, 3))
    K, R, T = pascal3d_viewpoint_to_opencv(**vp)
    uv, z = project(K, transform_points(R, T, X))
    assert (z > 0).all()
    # the toolbox's image coordinates put the first pixel's centre at 1, OpenCV's at 0
    np.testing.assert_allclose(uv, toolbox_project(X, **vp) - 1.0, atol=1e-9)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    back = opencv_to_pascal3d_viewpoint(K, R, T)
    assert back.pop("axis_offset_deg") < 1e-6
    for k, v in vp.items():
        if k == "focal":  # written as focal 1, viewport = the focal in pixels
            assert back["focal"] * back["viewport"] == pytest.approx(v * vp["viewport"])
        elif k != "viewport":
            assert back[k] == pytest.approx(v, abs=1e-9), k
    assert float(pascal3d_azimuth(R)) == pytest.approx(vp["azimuth"], abs=1e-9)


def test_a_camera_off_the_origin_is_written_as_its_nearest_viewpoint():
    K, R, T = pascal3d_viewpoint_to_opencv(**VIEWS[0])
    T2 = T + np.array([0.3, -0.2, 0.0])  # the origin is now off the optical axis
    vp = opencv_to_pascal3d_viewpoint(K, R, T2)
    offset = vp.pop("axis_offset_deg")
    assert np.rad2deg(np.arctan(np.hypot(0.3, 0.2) / T2[2])) == pytest.approx(offset, abs=1e-6)
    K3, R3, T3 = pascal3d_viewpoint_to_opencv(**vp)
    np.testing.assert_allclose(-R3.T @ T3, -R.T @ T2, atol=1e-9)  # same camera centre
    uv, _ = project(K, T2[None])  # the origin stays where it was in the image
    np.testing.assert_allclose(project(K3, T3[None])[0], uv, atol=1e-9)


def _record(objects: list[dict]) -> dict:
    fields = ("class", "bbox", "viewpoint", "cad_index", "difficult", "anchors")
    arr = np.zeros((1, len(objects)), dtype=[(f, "O") for f in fields])
    for i, o in enumerate(objects):
        arr[0, i] = tuple(o.get(f, np.zeros((0, 0))) for f in fields)
    return arr


def test_reader_converts_a_toolbox_record_onto_its_keypoints_and_box(tmp_path):
    root = tmp_path / "PASCAL3D"
    for d in ("Annotations/car_pascal", "Images/car_pascal", "CAD/car"):
        (root / d).mkdir(parents=True)
    inst = make_instance_for("car", "test", 0, seed=3)
    mesh = inst.legacy_mesh()
    mesh.scale(1.0 / inst.size, center=np.zeros(3))  # Pascal3D+ CAD models are about one unit across
    o3d.io.write_triangle_mesh(str(root / "CAD/car/01.off"), mesh, write_ascii=True)
    V = np.asarray(o3d.io.read_triangle_mesh(str(root / "CAD/car/01.off")).vertices)
    vp = dict(VIEWS[0], distance=8.0, px=320.0, py=240.0)
    x = toolbox_project(V, **vp)
    kp = {"front": {"location": x[0], "status": 1}, "back": {"location": x[len(V) // 2], "status": 1}}
    bbox = np.array([np.floor(x[:, 0].min()), np.floor(x[:, 1].min()), np.ceil(x[:, 0].max()), np.ceil(x[:, 1].max())])
    W, H = 640, 480
    assert bbox[0] > 1 and bbox[1] > 1 and bbox[2] < W and bbox[3] < H
    cv2.imwrite(str(root / "Images/car_pascal/2008_000001.jpg"), np.full((H, W, 3), 128, np.uint8))
    objects = [
        {"class": "person", "bbox": np.array([1.0, 1, 50, 80])},  # another class: not read
        {"class": "car", "bbox": bbox, "viewpoint": vp, "cad_index": 1, "difficult": 0, "anchors": kp},
        {"class": "car", "bbox": bbox, "viewpoint": dict(vp, distance=0.0), "cad_index": 1},  # no continuous viewpoint
        {"class": "car", "bbox": bbox, "viewpoint": vp, "cad_index": 1, "difficult": 1},  # left out (the toolbox does)
    ]
    scipy.io.savemat(str(root / "Annotations/car_pascal/2008_000001.mat"), {"record": {
        "filename": "2008_000001.jpg", "imgsize": np.array([W, H, 3.0]), "objects": _record(objects)}})
    (root / "Annotations/car_pascal/2008_000002.mat").write_bytes(b"not a mat file")

    assert detect_format(root) == "pascal3d"
    ts = read_testset(root, category="car")
    assert [r.name.split(": ")[-1] for r in ts.images] == ["object 2"]
    assert len(ts.errors) == 1 and "2008_000002.mat" in ts.errors[0] and "not a Pascal3D+ record" in ts.errors[0]
    r = ts.images[0]
    assert r.instance == "car/01" and ts.clouds["car/01"].name == "01.off" and r.image_hw == (H, W)
    uv, z = project(r.K, transform_points(r.R, r.T, V))
    assert (z > 0).all()
    for name, i in (("front", 0), ("back", len(V) // 2)):  # the keypoints, as the toolbox placed them
        np.testing.assert_allclose(uv[i], kp[name]["location"] - 1.0, atol=1e-6)
    # the box (pixel edges) holds the projected model, with at most the record's rounding around it
    box = r.box
    np.testing.assert_allclose(box, box_matlab_to_edges(bbox))
    lo, hi = uv.min(0), uv.max(0)
    assert np.all(box[:2] <= lo + 0.5) and np.all(box[2:] >= hi - 0.5)
    assert np.all(box[:2] >= lo - 2.0) and np.all(box[2:] <= hi + 2.0)
