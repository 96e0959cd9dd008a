"""A user's data folder in other layouts runs through the same DAG (issue 7): the ingest rule converts
a 7-Scenes-layout RGBD capture and an image folder, the capture's reference poses reach the quality
report (never training), and a folder in no known layout is excluded with a reason naming it while
the others go on. A real Snakemake run."""

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest
import yaml

from vpdr.geometry import w2c_to_c2w
from vpdr.io import sequence as seqio
from vpdr.synth import SynthConfig, generate_sequence

REPO = Path(__file__).resolve().parents[2]
SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))


def _as_7scenes(seq: Path, gt: Path, out: Path) -> None:
    """Rewrite a generated RGBD sequence in the 7-Scenes layout (camera-to-world pose files)."""
    out.mkdir(parents=True)
    cams = seqio.read_cameras(gt / seqio.CAMERAS)
    np.savetxt(out / "camera-intrinsics.txt", cams["K"][0])
    M = w2c_to_c2w(cams["R"], cams["T"])
    for i, (rgb, d) in enumerate(zip(seqio.list_frames(seq / seqio.RGB_DIR), seqio.list_frames(seq / seqio.DEPTH_DIR),
                                     strict=True)):
        n = 10 * i + 100  # 7-Scenes style numbering that does not start at 0 nor step by 1
        cv2.imwrite(str(out / f"frame-{n:06d}.color.png"), cv2.imread(str(rgb)))
        cv2.imwrite(str(out / f"frame-{n:06d}.depth.png"), cv2.imread(str(d), cv2.IMREAD_UNCHANGED))
        np.savetxt(out / f"frame-{n:06d}.pose.txt", M[i])


@pytest.mark.slow
def test_captures_in_other_layouts_run_through_the_dag(tmp_path):
    root, gen = tmp_path / "data", tmp_path / "gen"
    # a 60-degree arc in 16 frames: 4-degree steps, as RGBD tracking needs (the toy chair keeps <= 5)
    rgbd = SynthConfig(height=120, width=160, n_frames=(16, 16), arc_deg=(60.0, 60.0), max_step_deg=0)
    generate_sequence("chair", 0, gen / "seq", gen / "gt", rgbd, seed=3)
    _as_7scenes(gen / "seq", gen / "gt", root / "chair" / "kitchen")
    (root / "chair" / "notes").mkdir(parents=True)
    (root / "chair" / "notes" / "readme.txt").write_text("not a capture")
    photos = root / "car" / "photos"
    photos.mkdir(parents=True)
    generate_sequence("car", 0, gen / "car", gen / "cargt", SynthConfig(height=60, width=80, n_frames=(6, 6),
                                                                         max_step_deg=0), seed=3)
    for i, p in enumerate(seqio.list_frames(gen / "car" / seqio.RGB_DIR)):
        cv2.imwrite(str(photos / f"IMG_{2000 + i}.JPG"), cv2.imread(str(p)))

    config = yaml.safe_load((REPO / "config.yaml").read_text())
    config["data"] = {"source": "folder", "root": str(root)}  # layout: auto (detected per sequence)
    config["categories"] = {
        "car": {"modality": "rgb", "n_train_sequences": 1, "n_heldout_sequences": 0, "n_test_images": 0},
        "chair": {"modality": "rgbd", "n_train_sequences": 2, "n_heldout_sequences": 0, "n_test_images": 0},
    }
    (tmp_path / "cfg.yaml").write_text(yaml.safe_dump(config))
    work = tmp_path / "work"
    targets = ["results/reconstruction/chair/kitchen.json", "results/reconstruction/chair/notes.json",
               "results/frames/car/photos"]
    r = subprocess.run([SNAKEMAKE, *targets, "-j2", "-s", str(REPO / "Snakefile"), "--directory", str(work),
                        "--configfile", str(tmp_path / "cfg.yaml"), "--quiet", "progress"],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]

    # the 7-Scenes capture: renumbered frames, its reference poses converted to world-to-camera
    ing = work / "resources" / "ingested" / "chair"
    assert len(seqio.list_frames(ing / "sequences" / "kitchen" / seqio.RGB_DIR)) == 16
    ref = seqio.read_cameras(ing / "ground_truth" / "kitchen" / seqio.CAMERAS)
    gt = seqio.read_cameras(gen / "gt" / seqio.CAMERAS)
    np.testing.assert_allclose(ref["R"], gt["R"], atol=1e-6)
    np.testing.assert_allclose(ref["T"], gt["T"], atol=1e-6)
    # ... and the quality report measures the RGBD tracking against them (metric: rigid alignment)
    q = json.loads((work / "results" / "reconstruction" / "chair" / "kitchen.json").read_text())
    assert q["method"] == "kinectfusion" and q["n_registered"] >= 14
    assert q["rot_err_med_deg"] < 3.0 and q["centre_err_med_rel"] < 0.05, q

    # the folder in no known layout: excluded with a reason that names it and the layouts
    bad = json.loads((work / "results" / "reconstruction" / "chair" / "notes.json").read_text())
    assert bad["status"] == "excluded" and "unknown capture layout" in bad["reason"]
    assert "notes" in bad["reason"] and "7-Scenes" in bad["reason"]

    # the image folder: frames extracted from the renamed photos, in their sorted order, all kept
    frames = work / "results" / "frames" / "car" / "photos"
    index = pd.read_parquet(frames / "frames.parquet")
    assert index["selected"].all() and index["source_frame"].tolist() == list(range(6))
    first = seqio.read_rgb(frames / "images" / "000000.png")
    assert first.shape == (60, 80, 3)
    source = seqio.read_rgb(seqio.list_frames(gen / "car" / seqio.RGB_DIR)[0])
    assert np.abs(first.astype(int) - source).mean() < 5  # the same picture, through JPEG
