"""A user's own single-image test set scored by the DAG (issue 15): the synthetic test set written as
each of the three formats (plain annotations.json, CO3D, Pascal3D+), given as
``categories.car.testset`` of a ``data.source: folder`` config, gives the table the synthetic path
gives with the same checkpoints (:func:`vpdr.evaluate.run.evaluate_category` on the generator's
test set), and bad annotations are named while the other images are scored. A real Snakemake run
(one training, then only ``evaluate`` and ``tables`` again per format)."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from vpdr.config import from_dict
from vpdr.evaluate.run import EvalConfig, evaluate_category
from vpdr.synth import SynthConfig, generate_sequence, generate_testset
from vpdr.testsets import read_testset, write_testset
from vpdr.testsets.pascal3d import nearest_pascal3d_cameras

REPO = Path(__file__).resolve().parents[2]
SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))
EVALUATE = {"testset_size": [96, 128]}  # the synthetic crops' size: the same pixels reach the networks
SCORES = ("e_R", "e_C", "e_R_rel", "e_T_rel", "AP_eR", "AP_eC", "accurate_R", "accurate_C", "AVP_4", "AVP_8",
          "AVP_16", "AVP_24", "n_images", "s_G")


def _add_bad_records(folder: Path) -> list[str]:
    """Append broken copies of the first image to a plain annotations.json; returns their files."""
    ann = json.loads((folder / "annotations.json").read_text())
    good = ann["images"][0]
    bad = [dict(good, file="images/missing.png"),
           dict(good, file="images/not_a_rotation.png", R=(np.asarray(good["R"]) * [[1], [1], [-1]]).tolist()),
           dict(good, file="images/box_outside.png", box=[-40.0, 10.0, 60.0, 50.0]),
           dict(good, file="images/short_T.png", T=good["T"][:2])]
    for b in bad[1:]:
        shutil.copyfile(folder / good["file"], folder / b["file"])
    ann["images"] += bad  # at the end: the good images keep their T_G half
    (folder / "annotations.json").write_text(json.dumps(ann))
    return [b["file"] for b in bad]


def _same_rows(dag: dict, ref: dict) -> None:
    for table in ("posest", "ablation"):
        got = {r["method"]: r for r in dag[table]}
        assert set(got) == {r["method"] for r in ref[table]}, table
        for r in ref[table]:
            for k in SCORES:
                assert got[r["method"]][k] == pytest.approx(r[k], abs=1e-6, rel=0), (table, r["method"], k)


@pytest.mark.slow
def test_folder_test_sets_score_as_the_synthetic_one(tmp_path):
    data, sets = tmp_path / "data", tmp_path / "testsets"
    cfg = SynthConfig(n_frames=(12, 12), max_step_deg=0.0, test_instances=2)
    generate_sequence("car", 0, data / "car" / "kitchen", tmp_path / "gt", cfg, seed=3)
    synthetic = tmp_path / "synthetic_testset"
    generate_testset("car", synthetic, cfg, seed=3, n_images=8)

    records = read_testset(synthetic)
    shutil.copytree(synthetic, sets / "plain")
    bad = _add_bad_records(sets / "plain")
    write_testset(records, sets / "co3d" / "car", "co3d", "car")
    # Pascal3D+ holds each camera's nearest viewpoint (looking at the origin); the synthetic path is
    # scored on the same cameras, written in the plain format
    snapped = nearest_pascal3d_cameras(records)
    write_testset(snapped, sets / "pascal3d", "pascal3d", "car")
    write_testset(snapped, tmp_path / "synthetic_as_pascal3d", "plain", "car")

    config = yaml.safe_load((REPO / "config.yaml").read_text())
    config["data"] = {"source": "folder", "root": str(data)}
    config["ablations"] = []
    config["train"] = {"steps": 4, "steps_stage2": 2, "batch_size": 2, "augment_warmup": 2, "checkpoint_every": 2,
                       "plateau_window": 2}
    config["baselines"] = {"steps": 4, "plateau_window": 2}
    config["evaluate"] = dict(EVALUATE)
    work = tmp_path / "work"
    cases = [("plain", sets / "plain", synthetic), ("co3d", sets / "co3d" / "car", synthetic),
             ("pascal3d", sets / "pascal3d", tmp_path / "synthetic_as_pascal3d")]
    ev = from_dict(EvalConfig, EVALUATE, "evaluate")
    models = work / "results" / "models" / "car"
    for fmt, folder, reference in cases:
        config["categories"] = {"car": {"modality": "rgb", "n_train_sequences": 1, "n_heldout_sequences": 0,
                                        "n_test_images": 0, "testset": str(folder)}}
        (tmp_path / "cfg.yaml").write_text(yaml.safe_dump(config))
        r = subprocess.run([SNAKEMAKE, "results/tables/posest.csv", "-j2", "-s", str(REPO / "Snakefile"),
                            "--directory", str(work), "--configfile", str(tmp_path / "cfg.yaml"), "--quiet",
                            "progress"], capture_output=True, text=True, timeout=1500)
        assert r.returncode == 0, f"{fmt}: {r.stderr[-3000:]}"
        dag = json.loads((work / "results" / "eval" / "car.json").read_text())
        checkpoints = {"vpdr": models / "vpdr" / "stage2.pt", "vpnet_aligned": models / "vpnet_aligned" / "model.pt"}
        ref = evaluate_category("car", "rgb", ev, config["seed"], checkpoints, testset_dir=reference)
        _same_rows(dag, ref)
        assert dag["posest"][0]["n_images"] == 4 and dag["posest"][0]["test_set"] == "single-image"
        # the images' clouds (the instances' points, Pascal3D+'s CAD samples) give completion rows
        assert {r["method"] for r in dag["completion"]} >= {"VpDR-Net", "VpDR-Net-S", "Aubry et al. (retrieval)"}
        table = pd.read_csv(work / "results" / "tables" / "posest.csv")
        assert table["AVP_4"].between(0, 1).all() and len(table) == 3
        if fmt == "plain":
            prefix = f"{sets / 'plain' / 'annotations.json'}: image "
            errors = {e.removeprefix(prefix).split(":")[0]: e for e in dag["testset_errors"]}
            assert set(errors) == set(bad) and len(dag["testset_errors"]) == len(bad)
            assert "unreadable image" in errors["images/missing.png"]
            assert "R is not a rotation" in errors["images/not_a_rotation.png"]
            assert "outside the 128x96 image" in errors["images/box_outside.png"]
            assert "T: expected shape (3,)" in errors["images/short_T.png"]
        else:
            assert dag["testset_errors"] == []
