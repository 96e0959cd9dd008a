import json

import numpy as np
import pytest

from vpdr.io import sequence as seq


def test_intrinsics_round_trip(tmp_path):
    K = np.array([[250.0, 0, 159.5], [0, 251.0, 119.5], [0, 0, 1]])
    seq.write_intrinsics(tmp_path / "i.json", K, 320, 240, distortion={"k1": -0.1, "k2": 0.01})
    d = seq.read_intrinsics(tmp_path / "i.json")
    np.testing.assert_array_equal(d["K"], K)
    assert (d["width"], d["height"], d["model"]) == (320, 240, "OPENCV")
    assert d["distortion"] == {"k1": -0.1, "k2": 0.01, "p1": 0.0, "p2": 0.0}


def test_intrinsics_errors_name_file_and_key(tmp_path):
    p = tmp_path / "intrinsics.json"
    p.write_text(json.dumps({"width": 320, "height": 240, "fx": 1.0, "fy": 1.0, "cx": 1.0}))
    with pytest.raises(ValueError, match=r"intrinsics\.json: missing key 'cy'"):
        seq.read_intrinsics(p)
    p.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        seq.read_intrinsics(p)


def test_depth_png_is_millimetres(tmp_path, rng):
    D = rng.uniform(0.3, 4.0, size=(20, 30)).astype(np.float32)
    D[0, 0] = 0.0
    D[1, 1] = np.nan
    seq.write_depth_png(tmp_path / "d.png", D)
    back = seq.read_depth_png(tmp_path / "d.png")
    assert back[0, 0] == 0 and back[1, 1] == 0
    m = D > 0
    assert np.abs(back[m] - D[m]).max() <= 0.0005 + 1e-7


def test_rgb_round_trip_and_unreadable(tmp_path, rng):
    im = rng.integers(0, 255, size=(10, 12, 3), dtype=np.uint8)
    seq.write_rgb(tmp_path / "a.png", im)
    np.testing.assert_array_equal(seq.read_rgb(tmp_path / "a.png"), im)
    (tmp_path / "b.png").write_bytes(b"\x89PNG truncated")
    with pytest.raises(ValueError, match=r"b\.png: unreadable image"):
        seq.read_rgb(tmp_path / "b.png")
