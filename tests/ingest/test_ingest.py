"""Ingest adapters on small synthetic captures in each layout (numbers checked against what was written)."""

import json

import cv2
import numpy as np
import pytest

from vpdr.frames import FramesConfig, extract_frames
from vpdr.geometry import intrinsics_matrix, look_at, w2c_to_c2w, w2c_to_middlebury_par
from vpdr.ingest import detect_layout, ingest_sequence, read_middlebury_par
from vpdr.ingest.__main__ import main as cli
from vpdr.io import sequence as seqio

H, W = 48, 64
K = intrinsics_matrix(60.0, 60.0, 31.5, 23.5)


def _poses(n):
    ang = np.linspace(0, 1.0, n)
    eye = np.stack([2 * np.cos(ang), 2 * np.sin(ang), np.full(n, 0.4)], axis=1)
    return look_at(eye, np.zeros((n, 3)))


def _image(rng):
    return rng.integers(0, 255, (H, W, 3), dtype=np.uint8)


def make_7scenes(folder, rng, n=3, depth_mm=1500):
    folder.mkdir(parents=True)
    R, T = _poses(n)
    M = w2c_to_c2w(R, T)
    np.savetxt(folder / "camera-intrinsics.txt", K)
    for i in range(n):
        seqio.write_rgb(folder / f"frame-{i:06d}.color.jpg", _image(rng))
        d = np.full((H, W), depth_mm, np.uint16)
        d[0, :5] = 65535  # 7-Scenes' invalid marker
        cv2.imwrite(str(folder / f"frame-{i:06d}.depth.png"), d)
        np.savetxt(folder / f"frame-{i:06d}.pose.txt", M[i])
    return R, T


def test_7scenes(tmp_path, rng):
    R, T = make_7scenes(tmp_path / "cap", rng)
    assert detect_layout(tmp_path / "cap") == "7scenes"
    s = ingest_sequence(tmp_path / "cap", tmp_path / "seq", tmp_path / "gt")
    assert s == {
        "layout": "7scenes",
        "n_frames": 3,
        "has_depth": True,
        "has_intrinsics": True,
        "model": "PINHOLE",
        "ground_truth": str(tmp_path / "gt" / "cameras.npz"),
    }
    d = seqio.read_depth_png(tmp_path / "seq" / "depth" / "000002.png")
    assert d[0, 0] == 0 and d[10, 10] == pytest.approx(1.5)
    gt = seqio.read_cameras(tmp_path / "gt" / "cameras.npz")
    np.testing.assert_allclose(gt["R"], R, atol=1e-9)
    np.testing.assert_allclose(gt["T"], T, atol=1e-9)
    np.testing.assert_array_equal(gt["frame_ids"], [0, 1, 2])
    np.testing.assert_allclose(seqio.read_intrinsics(tmp_path / "seq" / "intrinsics.json")["K"], K)
    assert detect_layout(tmp_path / "seq") == "project"


def test_depth_in_wrong_units_is_named(tmp_path, rng):
    make_7scenes(tmp_path / "cap", rng, depth_mm=2)  # "metres" written as integers
    with pytest.raises(ValueError, match="wrong units.*--depth-scale"):
        ingest_sequence(tmp_path / "cap", tmp_path / "seq")


def test_missing_pose_is_named(tmp_path, rng):
    make_7scenes(tmp_path / "cap", rng)
    (tmp_path / "cap" / "frame-000001.pose.txt").unlink()
    with pytest.raises(ValueError, match=r"frame-000001\.pose\.txt: missing pose file"):
        ingest_sequence(tmp_path / "cap", tmp_path / "seq", tmp_path / "gt")


def test_redwood_layout_is_renumbered(tmp_path, rng):
    cap = tmp_path / "cap"
    (cap / "rgb").mkdir(parents=True)
    (cap / "depth").mkdir()
    imgs = [_image(rng) for _ in range(3)]
    for i, img in enumerate(imgs):
        seqio.write_rgb(cap / "rgb" / f"{i + 1:05d}.png", img)
        seqio.write_depth_png(cap / "depth" / f"{i + 1:05d}.png", np.full((H, W), 0.8 + i))
    seqio.write_intrinsics(cap / "intrinsics.json", K, W, H)
    assert detect_layout(cap) == "project"
    with pytest.raises(ValueError, match="000000.png"):
        ingest_sequence(cap, cap)  # in place needs the project's numbering
    s = ingest_sequence(cap, tmp_path / "seq")
    assert s["n_frames"] == 3 and s["has_depth"] and s["ground_truth"] is None
    np.testing.assert_array_equal(seqio.read_rgb(tmp_path / "seq" / "rgb" / "000002.png"), imgs[2])
    assert seqio.read_depth_png(tmp_path / "seq" / "depth" / "000002.png")[0, 0] == pytest.approx(2.8)
    (cap / "depth" / "00003.png").unlink()
    with pytest.raises(ValueError, match="3 frames in rgb/ but 2 in depth/"):
        ingest_sequence(cap, tmp_path / "seq2")


def test_middlebury_par(tmp_path, rng):
    cap = tmp_path / "cap"
    cap.mkdir()
    R, T = _poses(3)
    vals = w2c_to_middlebury_par(K, R, T)
    lines = ["3"] + [f"im{i}.png " + " ".join(repr(float(x)) for x in v) for i, v in enumerate(vals)]
    (cap / "obj_par.txt").write_text("\n".join(lines) + "\n")
    for i in range(3):
        seqio.write_rgb(cap / f"im{i}.png", _image(rng))
    assert detect_layout(cap) == "middlebury"
    g = read_middlebury_par(cap / "obj_par.txt")
    np.testing.assert_allclose(g["R"], R)
    s = ingest_sequence(cap, tmp_path / "seq", tmp_path / "gt")
    assert s["n_frames"] == 3
    np.testing.assert_allclose(seqio.read_cameras(tmp_path / "gt" / "cameras.npz")["T"], T)
    (cap / "obj_par.txt").write_text("\n".join(lines[:2] + [lines[2][:-30]]) + "\n")
    with pytest.raises(ValueError, match="announces 3 images|camera line 2: expected 22 fields"):
        read_middlebury_par(cap / "obj_par.txt")


def test_transforms_json_errors(tmp_path):
    (tmp_path / "cap").mkdir()
    (tmp_path / "cap" / "transforms.json").write_text(json.dumps({"fl_x": 50, "w": 64, "h": 48}))
    with pytest.raises(ValueError, match="no 'frames' list"):
        ingest_sequence(tmp_path / "cap", tmp_path / "seq")


def test_unknown_layout(tmp_path):
    (tmp_path / "x").mkdir()
    with pytest.raises(ValueError, match="unknown capture layout"):
        detect_layout(tmp_path / "x")


def test_image_folder_with_distortion_is_undistorted(tmp_path):
    """Frames from a distorted lens come out as pinhole images of the undistorted camera."""
    Hs, Ws = 120, 160
    Kd = intrinsics_matrix(120.0, 120.0, 80.3, 59.6)
    dist = {"k1": -0.25, "k2": 0.06, "p1": 0.001, "p2": -0.0015}
    v, u = np.mgrid[0:Hs, 0:Ws].astype(np.float32)
    pinhole = (127 + 60 * np.sin(u / 6.0) + 60 * np.cos(v / 7.0)).astype(np.float32)
    # distorted capture: each distorted pixel shows the pinhole (K) image at its undistorted point
    dvec = np.array([dist[k] for k in ("k1", "k2", "p1", "p2")])
    pts = np.stack([u.ravel(), v.ravel()], 1)[:, None].astype(np.float64)
    und = cv2.undistortPoints(pts, Kd, dvec, P=Kd)[:, 0].reshape(Hs, Ws, 2).astype(np.float32)
    distorted = cv2.remap(pinhole, und[..., 0], und[..., 1], cv2.INTER_LINEAR)
    cap = tmp_path / "cap"
    cap.mkdir()
    for i in range(2):
        seqio.write_rgb(
            cap / f"img_{i}.png", np.repeat(np.clip(distorted, 0, 255).astype(np.uint8)[..., None], 3, 2)
        )
    seqio.write_intrinsics(cap / "intrinsics.json", Kd, Ws, Hs, distortion=dist)
    assert detect_layout(cap) == "image_folder"
    s = ingest_sequence(cap, tmp_path / "seq")
    assert s["model"] == "OPENCV"
    intr = seqio.read_intrinsics(tmp_path / "seq" / "intrinsics.json")
    assert intr["distortion"] == pytest.approx(dist)

    df = extract_frames(
        tmp_path / "seq" / "rgb",
        tmp_path / "frames" / "images",
        intr,
        FramesConfig(max_frames=None, select_sharpest=False),
        intrinsics_path=tmp_path / "frames" / "intrinsics.json",
    )
    out_intr = seqio.read_intrinsics(tmp_path / "frames" / "intrinsics.json")
    assert out_intr["model"] == "PINHOLE" and df.attrs["undistorted"]
    K_new = out_intr["K"]
    out = seqio.read_rgb(tmp_path / "frames" / "images" / "000000.png")[..., 0].astype(np.float32)
    # expected: the pinhole image seen through K_new, i.e. pinhole(K K_new^-1 x)
    A = (Kd @ np.linalg.inv(K_new))[:2]
    expect = cv2.warpAffine(pinhole, A, (Ws, Hs), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
    inner = (slice(10, -10), slice(10, -10))
    err = np.abs(out - expect)[inner].mean()
    err_raw = np.abs(distorted - pinhole)[inner].mean()
    assert err < 3.0 and err_raw > 8 * err


def test_cli(tmp_path, rng, capsys):
    make_7scenes(tmp_path / "cap", rng)
    assert cli([str(tmp_path / "cap"), str(tmp_path / "seq"), "--ground-truth", str(tmp_path / "gt")]) == 0
    assert json.loads(capsys.readouterr().out)["n_frames"] == 3
    assert cli([str(tmp_path / "nothing"), str(tmp_path / "seq2")]) == 2
