"""One broken sequence never takes the others down: a real Snakemake run on a user-style data
folder where one video is truncated and one RGBD sequence has depth in the wrong units."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from vpdr.io import open_store
from vpdr.io import sequence as seqio
from vpdr.synth import SynthConfig, generate_sequence

REPO = Path(__file__).resolve().parents[2]
SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))


@pytest.mark.slow
def test_bad_sequences_are_excluded_with_their_reason(tmp_path):
    root = tmp_path / "data"
    cfg = SynthConfig(n_frames=(24, 24), max_step_deg=0)  # 240x320: SfM needs ~15 degree steps
    gt = tmp_path / "gt"
    generate_sequence("car", 0, root / "car" / "good", gt / "good", cfg, seed=1)
    generate_sequence("car", 1, root / "car" / "truncated", gt / "truncated", cfg, seed=1)
    video = root / "car" / "truncated" / "video.mp4"
    video.write_bytes(video.read_bytes()[:2000])  # a download that stopped early
    shutil.rmtree(root / "car" / "truncated" / "rgb")
    rgbd = SynthConfig(height=60, width=80, n_frames=(8, 8), max_step_deg=0, n_clutter=2)
    generate_sequence("chair", 0, root / "chair" / "metres_as_mm", gt / "mm", rgbd, seed=1)
    for p in seqio.list_frames(root / "chair" / "metres_as_mm" / "depth"):  # values 1000x too small
        d = seqio.read_depth_png(p)
        seqio.write_depth_png(p, d / 1000.0)  # metres written where millimetres belong
    config = yaml.safe_load((REPO / "config.yaml").read_text())
    config["data"] = {"source": "folder", "root": str(root)}
    config["categories"] = {
        "car": {"modality": "rgb", "n_train_sequences": 2, "n_heldout_sequences": 0, "n_test_images": 0},
        "chair": {"modality": "rgbd", "n_train_sequences": 1, "n_heldout_sequences": 0, "n_test_images": 0},
    }
    (tmp_path / "cfg.yaml").write_text(yaml.safe_dump(config))
    work = tmp_path / "work"
    # targets first: --configfile and --quiet take several values and would swallow them
    r = subprocess.run([SNAKEMAKE, "results/reconstruction/quality.csv", "-j2", "-s", str(REPO / "Snakefile"),
                        "--directory", str(work), "--configfile", str(tmp_path / "cfg.yaml"),
                        "--quiet", "progress"], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    q = pd.read_csv(work / "results" / "reconstruction" / "quality.csv").set_index("sequence")
    bad = q.loc["truncated"]
    assert bad["status"] == "excluded" and "bad input" in bad["reason"] and "video.mp4" in bad["reason"]
    mm = q.loc["metres_as_mm"]
    assert mm["status"] == "excluded" and "millimetres" in mm["reason"]
    good = q.loc["good"]
    assert "bad input" not in str(good["reason"])
    assert len(open_store(work / "results" / "stores" / "recon" / "car" / "good.zarr")) > 0
    assert np.isfinite(good["registered_fraction"]) and good["registered_fraction"] > 0.5
    log = (work / "logs" / "extract_frames" / "car" / "truncated.log").read_text()
    assert "video.mp4" in log
