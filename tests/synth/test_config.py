"""SynthConfig validation and the command line."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import tiny_config

from vpdr.config import from_dict
from vpdr.io import sequence as seqio
from vpdr.synth import SynthConfig
from vpdr.synth.__main__ import main


def test_bad_values_name_the_field():
    with pytest.raises(ValueError, match=r"synth\.radius: range"):
        SynthConfig(radius=(2.0, 1.0))
    with pytest.raises(ValueError, match=r"synth\.height"):
        SynthConfig(height=0)
    with pytest.raises(ValueError, match=r"synth\.elevation_deg"):
        SynthConfig(elevation_deg=(2.0, 10.0))
    with pytest.raises(ValueError, match=r"synth\.n_clutter"):
        from_dict(SynthConfig, {"n_clutter": -1}, "synth")


def test_capture_mode_is_validated():
    with pytest.raises(ValueError, match=r"synth\.capture: expected one of \('walkaround', 'turntable'\), got 'orbit'"):
        SynthConfig(capture="orbit")
    with pytest.raises(ValueError, match=r"synth\.capture"):
        from_dict(SynthConfig, {"capture": "Turntable"}, "synth")
    for arc in ((0.0, 90.0), (180.0, 400.0)):
        with pytest.raises(ValueError, match=r"synth\.turntable_arc_deg: expected within \(0, 360\]"):
            SynthConfig(capture="turntable", turntable_arc_deg=arc)
    with pytest.raises(ValueError, match=r"synth\.turntable_arc_deg: range"):
        SynthConfig(turntable_arc_deg=(300.0, 200.0))
    # a tripod does not wobble: low elevations the walk-around's wobble forbids are fine
    with pytest.raises(ValueError, match=r"synth\.elevation_deg"):
        SynthConfig(elevation_deg=(3.0, 20.0))
    cfg = from_dict(SynthConfig, {"capture": "turntable", "elevation_deg": [3.0, 20.0]}, "synth")
    assert cfg.capture == "turntable" and cfg.turntable_arc_deg == (360.0, 360.0)


def test_from_yaml_like_dict():
    cfg = from_dict(SynthConfig, {"n_frames": [8, 12], "backdrop": False}, "synth")
    assert cfg.n_frames == (8, 12) and cfg.backdrop is False
    assert cfg.test_aspect == pytest.approx(0.75)


def test_cli_runs_a_sequence_and_the_oracle(tmp_path, caplog):
    s, g = tmp_path / "seq", tmp_path / "gt"
    main(
        [
            "sequence",
            "chair",
            "1",
            str(s),
            str(g),
            "--seed",
            "2",
            "--height",
            "30",
            "--width",
            "40",
            "--n-frames",
            "3",
            "3",
            "--max-step-deg",
            "0",
            "--gt-points",
            "500",
            "--backdrop",
            "false",
            "--n-clutter",
            "0",
        ]
    )
    meta = json.loads((g / seqio.META).read_text())
    assert meta["n_frames"] == 3 and meta["scene"]["walls"] == 0
    cams = seqio.read_cameras(g / seqio.CAMERAS)
    assert cams["R"].shape == (3, 3, 3)
    main(
        [
            "oracle",
            str(s),
            str(g),
            str(tmp_path / "o.zarr"),
            "--category",
            "chair",
            "--sequence",
            "seq",
            "--modality",
            "rgbd",
        ]
    )
    assert (tmp_path / "o.zarr").is_dir()
    with pytest.raises(SystemExit) as e:
        main(["testset", "--help"])
    assert e.value.code == 0


def test_changing_image_size_keeps_the_instance(tmp_path):
    from vpdr.synth import generate_sequence

    m1 = generate_sequence(
        "car", 4, tmp_path / "a", tmp_path / "ga", tiny_config(height=30, width=40), seed=1
    )
    m2 = generate_sequence("car", 4, tmp_path / "b", tmp_path / "gb", tiny_config(), seed=1)
    assert m1["shape_params"] == m2["shape_params"]
    c1 = seqio.read_cameras(tmp_path / "ga" / seqio.CAMERAS)
    c2 = seqio.read_cameras(tmp_path / "gb" / seqio.CAMERAS)
    np.testing.assert_array_equal(c1["R"], c2["R"])
