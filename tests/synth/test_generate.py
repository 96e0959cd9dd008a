"""Sequences against their own ground truth: depth on the mesh, layout, video, determinism."""

from __future__ import annotations

import json

import cv2
import numpy as np
import open3d as o3d
import pytest

from vpdr.geometry import depth_to_points, invert_pose, transform_points
from vpdr.io import sequence as seqio
from vpdr.synth import SynthConfig, generate_sequence
from vpdr.synth.generate import make_instance_for

CATS = ("car", "chair")


def _mesh_distance(gt_dir, pts: np.ndarray) -> np.ndarray:
    mesh = o3d.t.geometry.TriangleMesh.from_legacy(o3d.io.read_triangle_mesh(str(gt_dir / seqio.MESH)))
    sc = o3d.t.geometry.RaycastingScene(device=o3d.core.Device("CPU:0"))
    sc.add_triangles(mesh)
    return sc.compute_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy()


def _world_points(D, K, R, T, sel):
    Xc = depth_to_points(D.astype(np.float64), K)[sel]
    Ri, Ti = invert_pose(R, T)
    return transform_points(Ri, Ti, Xc)


@pytest.mark.parametrize("cat", CATS)
def test_clean_depth_backprojects_onto_mesh(sequences, cat):
    _, gt, meta = sequences[cat]
    cams = seqio.read_cameras(gt / seqio.CAMERAS)
    fr = seqio.read_gt_frames(gt / seqio.FRAMES)
    d = []
    for i in range(len(cams["R"])):
        d.append(
            _mesh_distance(
                gt, _world_points(fr["depth"][i], cams["K"][i], cams["R"][i], cams["T"][i], fr["mask"][i])
            )
        )
    d = np.concatenate(d)
    assert len(d) > 500  # the object is in view
    assert d.max() < 0.005 * meta["object_size"]
    assert np.median(d) < 1e-4 * meta["object_size"]


def test_sensor_depth_is_noisy_but_on_the_mesh(sequences):
    seq, gt, meta = sequences["chair"]
    cams = seqio.read_cameras(gt / seqio.CAMERAS)
    fr = seqio.read_gt_frames(gt / seqio.FRAMES)
    errs, holes = [], []
    for i in range(len(cams["R"])):
        D = seqio.read_depth_png(seq / seqio.DEPTH_DIR / seqio.frame_name(i))
        sel = fr["mask"][i] & (D > 0)
        errs.append(_mesh_distance(gt, _world_points(D, cams["K"][i], cams["R"][i], cams["T"][i], sel)))
        holes.append(((D == 0) & (fr["depth"][i] > 0)).mean())
        res = (D - fr["depth"][i])[(D > 0) & (fr["depth"][i] > 0)]
        assert 0.0005 < np.std(res) < 0.05  # metres: Kinect-like noise at 1-4 m, not zero
    e = np.concatenate(errs)
    assert np.median(e) < 0.005 * meta["object_size"]
    assert 0.005 < np.mean(holes) < 0.5  # some holes, mostly valid


def test_layout_and_intrinsics(sequences, tiny_cfg):
    seq, gt, meta = sequences["car"]
    N = meta["n_frames"]
    intr = seqio.read_intrinsics(seq / seqio.INTRINSICS)
    cams = seqio.read_cameras(gt / seqio.CAMERAS)
    assert (intr["width"], intr["height"]) == (tiny_cfg.width, tiny_cfg.height)
    np.testing.assert_allclose(cams["K"], np.broadcast_to(intr["K"], (N, 3, 3)))
    np.testing.assert_array_equal(cams["frame_ids"], np.arange(N))
    assert len(seqio.list_frames(seq / seqio.RGB_DIR)) == N == len(seqio.list_frames(seq / seqio.DEPTH_DIR))
    mm = cv2.imread(str(seq / seqio.DEPTH_DIR / seqio.frame_name(0)), cv2.IMREAD_UNCHANGED)
    assert mm.dtype == np.uint16 and mm.shape == (tiny_cfg.height, tiny_cfg.width)
    # rotations orthonormal; cameras look at the object (its centre projects inside the image)
    R, T = cams["R"], cams["T"]
    np.testing.assert_allclose(R @ R.swapaxes(1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    centre = (np.array(meta["bbox_min"]) + np.array(meta["bbox_max"])) / 2
    Xc = transform_points(R, T, np.broadcast_to(centre, (N, 1, 3)))[:, 0]
    uv = Xc[:, :2] / Xc[:, 2:] * intr["K"][0, 0] + intr["K"][:2, 2]
    assert np.all((uv > 0) & (uv < [tiny_cfg.width, tiny_cfg.height]))
    # object size is the mesh's bounding-box diagonal; canonical frame: base centre at the origin
    V = np.asarray(o3d.io.read_triangle_mesh(str(gt / seqio.MESH)).vertices)
    assert meta["object_size"] == pytest.approx(np.linalg.norm(V.max(0) - V.min(0)), rel=1e-6)
    np.testing.assert_allclose(((V.max(0) + V.min(0)) / 2)[:2], 0.0, atol=1e-9)
    assert V[:, 2].min() == pytest.approx(0.0, abs=1e-9)
    pts = np.asarray(o3d.io.read_point_cloud(str(gt / seqio.POINTS)).points)
    assert len(pts) == tiny_cfg.gt_points
    assert _mesh_distance(gt, pts).max() < 1e-5 * meta["object_size"]


def test_mp4_round_trip_keeps_frames(sequences):
    seq, _, meta = sequences["chair"]
    cap = cv2.VideoCapture(str(seq / seqio.VIDEO))
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(cv2.cvtColor(f, cv2.COLOR_BGR2RGB))
    assert len(frames) == meta["n_frames"]
    png = seqio.read_rgb(seq / seqio.RGB_DIR / seqio.frame_name(2))
    mse = np.mean((frames[2].astype(float) - png) ** 2)
    assert 10 * np.log10(255**2 / mse) > 20  # same frame, lossy codec


def test_instances_differ_in_shape():
    for cat in CATS:
        a, b = make_instance_for(cat, "train", 0, 0), make_instance_for(cat, "train", 1, 0)
        cont = [k for k, v in a.params.items() if isinstance(v, float)]
        assert len(cont) >= 6
        rel = [abs(a.params[k] - b.params[k]) / max(abs(a.params[k]), 1e-9) for k in cont]
        assert np.median(rel) > 0.02
        ext_a, ext_b = np.ptp(a.vertices, 0), np.ptp(b.vertices, 0)
        assert np.abs(ext_a - ext_b).max() > 0.02 * a.size  # bounding boxes differ by centimetres
        # and the surfaces differ: a's points are far from b's mesh somewhere
        from vpdr.synth.shapes import sample_surface_points

        pa, _ = sample_surface_points(a, 3000, np.random.default_rng(0))
        sc = o3d.t.geometry.RaycastingScene(device=o3d.core.Device("CPU:0"))
        sc.add_triangles(b.tensor_mesh())
        assert (
            np.percentile(sc.compute_distance(o3d.core.Tensor(pa.astype(np.float32))).numpy(), 90)
            > 0.01 * a.size
        )


def test_shape_ranges_override_one_parameter_and_keep_the_others():
    """synth.shape_ranges moves an overridden parameter into its range; every other draw is the same
    instance's; a name the category lacks or a reversed range is refused by name."""
    plain = make_instance_for("car", "train", 4, 0)
    moved = make_instance_for("car", "train", 4, 0, {"cabin_offset": [-0.18, -0.10]})
    assert -0.18 <= moved.params["cabin_offset"] <= -0.10
    assert {k: v for k, v in moved.params.items() if k != "cabin_offset"} \
        == {k: v for k, v in plain.params.items() if k != "cabin_offset"}
    cabin = lambda inst: np.concatenate([p.vertices for p in inst.parts if p.label == "cabin"])  # noqa: E731
    # the cabin sits rearwards of the body's middle (x forward, the instance centred on its box)
    assert cabin(moved)[:, 0].mean() < -0.05 * moved.params["length"]
    with pytest.raises(ValueError, match=r"synth\.shape_ranges\.seat_width: not a car parameter"):
        make_instance_for("car", "train", 0, 0, {"seat_width": [0.4, 0.5]})
    with pytest.raises(ValueError, match=r"synth\.shape_ranges\.nose_drop: expected \[low, high\]"):
        make_instance_for("car", "train", 0, 0, {"nose_drop": [0.2, 0.1]})
    with pytest.raises(ValueError, match=r"synth\.shape_ranges: expected a mapping"):
        SynthConfig(shape_ranges=[0.1, 0.2])


def test_canonical_frame_front_is_plus_x():
    car = make_instance_for("car", "train", 2, 0)
    lights = {
        lab: np.concatenate([p.vertices for p in car.parts if p.label == lab])
        for lab in ("light_front", "light_rear")
    }
    assert lights["light_front"][:, 0].min() > 0 > lights["light_rear"][:, 0].max()
    chair = make_instance_for("chair", "train", 2, 0)
    back = np.concatenate([p.vertices for p in chair.parts if p.label == "back"])
    assert back[:, 0].mean() < 0  # the back rest is behind the seat (x forward)


def test_generator_is_deterministic(tmp_path, sequences, tiny_cfg):
    s0, g0, _ = sequences["chair"]
    s1, g1 = tmp_path / "s" / "seq000", tmp_path / "g" / "seq000"
    generate_sequence("chair", 0, s1, g1, tiny_cfg, seed=3)
    files = [p.relative_to(s0) for p in s0.rglob("*.png")] + [seqio.INTRINSICS]
    for f in files:
        assert (s0 / f).read_bytes() == (s1 / f).read_bytes(), f
    for f in (seqio.CAMERAS, seqio.FRAMES, seqio.MESH, seqio.POINTS):
        assert (g0 / f).read_bytes() == (g1 / f).read_bytes(), f
    assert json.loads((g0 / seqio.META).read_text()) == json.loads((g1 / seqio.META).read_text())
    # another seed is another instance and path
    generate_sequence("chair", 0, tmp_path / "s2", tmp_path / "g2", tiny_cfg, seed=4)
    c0 = seqio.read_cameras(g0 / seqio.CAMERAS)
    c2 = seqio.read_cameras(tmp_path / "g2" / seqio.CAMERAS)
    assert (g0 / seqio.MESH).read_bytes() != (tmp_path / "g2" / seqio.MESH).read_bytes()
    assert not np.allclose(c0["T"][0], c2["T"][0])


def test_walkaround_output_is_pinned(sequences):
    """The default capture's random streams and renderer are unchanged: poses, mask sizes and pixels
    of the shared car sequence as recorded before the turntable mode was added."""
    seq, gt, meta = sequences["car"]
    assert meta["capture"] == "walkaround" and "turntable" not in meta
    cams = seqio.read_cameras(gt / seqio.CAMERAS)
    R0 = [
        [-0.99284308223, -0.082461361459, -0.086387139867],
        [0.044152499917, 0.418654506352, -0.907071640535],
        [0.110964727815, -0.904394011578, -0.412017355221],
    ]
    np.testing.assert_allclose(cams["R"][0], R0, atol=1e-10)
    np.testing.assert_allclose(cams["T"][0], [0.617800634487, 1.333364608363, 6.78657866833], atol=1e-10)
    np.testing.assert_allclose(cams["T"][-1], [0.149583639336, 0.367910538177, 7.193509237541], atol=1e-10)
    fr = seqio.read_gt_frames(gt / seqio.FRAMES)
    # tolerances allow another CPU's ray-triangle rounding, not another path or noise draw
    np.testing.assert_allclose(fr["mask"].sum(axis=(1, 2)), [798, 810, 1068, 1172, 840, 675], atol=3)
    # 32 background pixels: another noise draw (difference std 2.1 grey levels) moves most by > 1
    rgb0 = seqio.read_rgb(seq / seqio.RGB_DIR / seqio.frame_name(0))
    rgb5 = seqio.read_rgb(seq / seqio.RGB_DIR / seqio.frame_name(5))
    np.testing.assert_allclose(
        rgb0[30, 20:36, 0], [25, 52, 83, 52, 25, 12, 47, 19, 20, 22, 21, 54, 29, 35, 32, 35], atol=1
    )
    np.testing.assert_allclose(
        rgb5[5, 40:56, 1], [58, 106, 22, 38, 40, 38, 63, 114, 36, 90, 37, 39, 51, 62, 111, 68], atol=1
    )


def test_bad_category_is_named(tmp_path, tiny_cfg):
    with pytest.raises(ValueError, match="category: expected one of"):
        generate_sequence("sofa", 0, tmp_path / "s", tmp_path / "g", tiny_cfg, seed=0)
