"""Frame extraction (vpdr.frames): counts, sharpness selection, working resolution and intrinsics,
and the messages for bad input."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pandas as pd
import pytest

from vpdr.frames import FramesConfig, extract_frames, select_frames, sharpness
from vpdr.geometry import intrinsics_matrix
from vpdr.io import sequence as seqio


def textured(rng, H=120, W=160, shift=0):
    base = cv2.GaussianBlur((rng.random((H, W + 64, 3)) * 255).astype(np.uint8), (3, 3), 0.7)
    return np.ascontiguousarray(base[:, shift:shift + W])


def write_video(path, frames, fourcc="MJPG", fps=10):
    H, W = frames[0].shape[:2]
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, (W, H))
    assert w.isOpened()
    for f in frames:
        w.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    w.release()


def test_video_budget_counts_and_index(tmp_path):
    rng = np.random.default_rng(0)
    frames = [textured(rng, shift=i) for i in range(40)]
    write_video(tmp_path / "video.avi", frames)
    out = tmp_path / "work" / "images"
    df = extract_frames(tmp_path / "video.avi", out, None, FramesConfig(max_frames=10, stride=2, height=60))
    # 40 frames, budget 10 -> stride 4 -> 10 windows, one frame each
    assert df.attrs["stride"] == 4
    assert len(df) == 40 and df.selected.sum() == 10
    files = seqio.list_frames(out)
    assert [f.name for f in files] == [seqio.frame_name(i) for i in range(10)]
    assert seqio.read_rgb(files[0]).shape == (60, 80, 3)  # aspect kept from 160x120
    kept = df[df.selected].sort_values("frame")
    assert kept.frame.tolist() == list(range(10))
    assert all(4 * k <= s < 4 * k + 4 for k, s in enumerate(kept.source_frame))
    assert (df.frame[~df.selected] == -1).all()
    on_disk = pd.read_parquet(tmp_path / "work" / "frames.parquet")
    pd.testing.assert_frame_equal(on_disk, df)
    assert set(on_disk.columns) == {"frame", "source_frame", "sharpness", "selected"}
    assert on_disk.attrs["width"] == 80 and on_disk.attrs["height"] == 60
    # a rerun with fewer frames leaves no stale files behind
    extract_frames(tmp_path / "video.avi", out, None, FramesConfig(max_frames=5))
    assert len(seqio.list_frames(out)) == 5


def test_sharpest_frame_of_each_window_is_kept(tmp_path):
    rng = np.random.default_rng(1)
    src = tmp_path / "rgb"
    src.mkdir()
    stride, n = 3, 12
    sharp_at = rng.integers(0, stride, size=n // stride)  # one sharp frame per window, anywhere in it
    for i in range(n):
        img = textured(rng, shift=i)
        if i % stride != sharp_at[i // stride]:
            img = cv2.GaussianBlur(img, (0, 0), 1.5 + (i % 2))  # motion-blur stand-in
        seqio.write_rgb(src / seqio.frame_name(i), img)
    df = extract_frames(src, tmp_path / "out", None, FramesConfig(max_frames=None, stride=stride))
    expected = [k * stride + int(s) for k, s in enumerate(sharp_at)]
    assert df[df.selected].source_frame.tolist() == expected
    # the written frames are the sharp originals
    for k, s in enumerate(expected):
        np.testing.assert_array_equal(seqio.read_rgb(tmp_path / "out" / seqio.frame_name(k)),
                                      seqio.read_rgb(src / seqio.frame_name(s)))
    # even spacing when selection is off
    df2 = extract_frames(src, tmp_path / "out2", None, FramesConfig(max_frames=None, stride=stride,
                                                                    select_sharpest=False))
    assert df2[df2.selected].source_frame.tolist() == [0, 3, 6, 9]
    assert sharpness(seqio.read_rgb(src / seqio.frame_name(expected[0]))) > 2 * df.sharpness.min()


def test_select_frames_window_and_ties():
    s = np.array([1.0, 5.0, 9.0, 2.0, 2.0, 7.0, 3.0])
    np.testing.assert_array_equal(select_frames(s, 3, None, True), [2, 5, 6])
    np.testing.assert_array_equal(select_frames(s, 3, 2, True), [1, 3, 6])  # first 2 of each window
    np.testing.assert_array_equal(select_frames(s, 3, None, False), [0, 3, 6])


def test_intrinsics_follow_the_resize(tmp_path):
    """A 2x2 white block centred at source pixel (100.5, 40.5) lands on the working pixel that the
    scaled K predicts: (100.5 + 0.5) / 2 - 0.5 = 50, (40.5 + 0.5) / 2 - 0.5 = 20."""
    src = tmp_path / "rgb"
    src.mkdir()
    for i in range(2):
        img = np.zeros((120, 160, 3), np.uint8)
        img[40:42, 100:102] = 255
        seqio.write_rgb(src / seqio.frame_name(i), img)
    K = intrinsics_matrix(150.0, 152.0, 100.5, 40.5)  # principal point on the block
    intr = {"K": K, "width": 160, "height": 120, "model": "PINHOLE"}
    df = extract_frames(src, tmp_path / "out", intr, FramesConfig(height=60, width=80),
                        intrinsics_path=tmp_path / "intrinsics.json")
    Kw = np.array(df.attrs["K"])
    np.testing.assert_allclose(Kw, [[75.0, 0, 50.0], [0, 76.0, 20.0], [0, 0, 1]])
    img = seqio.read_rgb(tmp_path / "out" / seqio.frame_name(0))
    v, u = np.unravel_index(np.argmax(img[..., 0]), img.shape[:2])
    assert (u, v) == (round(Kw[0, 2]), round(Kw[1, 2]))
    written = seqio.read_intrinsics(tmp_path / "intrinsics.json")
    np.testing.assert_allclose(written["K"], Kw)
    assert (written["width"], written["height"]) == (80, 60)
    # a plain dict of fx, fy, cx, cy works too; the wrong aspect ratio is refused
    df = extract_frames(src, tmp_path / "out", {"fx": 150.0, "fy": 152.0, "cx": 100.5, "cy": 40.5},
                        FramesConfig(width=80))
    np.testing.assert_allclose(df.attrs["K"], Kw)
    with pytest.raises(ValueError, match="aspect ratio"):
        extract_frames(src, tmp_path / "out", {**intr, "width": 100}, FramesConfig())


def test_truncated_and_unreadable_videos(tmp_path):
    rng = np.random.default_rng(2)
    frames = [textured(rng, shift=i) for i in range(20)]
    write_video(tmp_path / "v.avi", frames, "MJPG")
    data = (tmp_path / "v.avi").read_bytes()
    (tmp_path / "cut.avi").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=r"cut\.avi.*truncated"):
        extract_frames(tmp_path / "cut.avi", tmp_path / "out", None, FramesConfig())
    # mp4 keeps its index at the end: a truncated mp4 does not open at all
    write_video(tmp_path / "v.mp4", frames, "mp4v")
    data = (tmp_path / "v.mp4").read_bytes()
    (tmp_path / "cut.mp4").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=r"cut\.mp4.*cannot open.*re-encode"):
        extract_frames(tmp_path / "cut.mp4", tmp_path / "out", None, FramesConfig())
    (tmp_path / "text.mp4").write_text("not a video")
    with pytest.raises(ValueError, match="cannot open"):
        extract_frames(tmp_path / "text.mp4", tmp_path / "out", None, FramesConfig())
    with pytest.raises(ValueError, match="no such video file or image folder"):
        extract_frames(tmp_path / "missing.mp4", tmp_path / "out", None, FramesConfig())


def test_zero_or_one_frame(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match=r"empty: 0 image\(s\).*at least 2"):
        extract_frames(empty, tmp_path / "out", None)
    seqio.write_rgb(empty / seqio.frame_name(0), np.zeros((8, 8, 3), np.uint8))
    with pytest.raises(ValueError, match=r"1 image\(s\).*at least 2"):
        extract_frames(empty, tmp_path / "out", None)
    write_video(tmp_path / "one.avi", [np.zeros((32, 32, 3), np.uint8)])
    with pytest.raises(ValueError, match=r"one\.avi: decoded 1 frame"):
        extract_frames(tmp_path / "one.avi", tmp_path / "out", None)


def test_frames_of_different_sizes_name_the_file(tmp_path):
    src = tmp_path / "rgb"
    src.mkdir()
    seqio.write_rgb(src / "000000.png", np.zeros((40, 60, 3), np.uint8))
    seqio.write_rgb(src / "000001.png", np.zeros((40, 60, 3), np.uint8))
    seqio.write_rgb(src / "000002.png", np.zeros((30, 60, 3), np.uint8))
    with pytest.raises(ValueError, match=r"000002\.png: size 60x30 differs"):
        extract_frames(src, tmp_path / "out", None)
    (src / "000002.png").write_bytes(b"\x89PNG truncated")
    with pytest.raises(ValueError, match=r"000002\.png: unreadable"):
        extract_frames(src, tmp_path / "out", None)


def test_parquet_index_is_readable_json_attrs(tmp_path):
    rng = np.random.default_rng(3)
    src = tmp_path / "rgb"
    src.mkdir()
    for i in range(4):
        seqio.write_rgb(src / seqio.frame_name(i), textured(rng, 40, 60, i))
    extract_frames(src, tmp_path / "out", None, FramesConfig(), index_path=tmp_path / "idx" / "f.parquet")
    df = pd.read_parquet(tmp_path / "idx" / "f.parquet")
    assert df.source_frame.tolist() == [0, 1, 2, 3] and df.selected.all()
    json.dumps(df.attrs)  # plain types only
