"""`vpdr init-config` (issue 15): a complete config from a data folder, that the DAG plans with no
other config and from another working directory; and the toy categories of config.yaml can no
longer be merged silently under a user's --configfile. Real Snakemake dry runs."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from vpdr.cli import main
from vpdr.init_config import REPLACE_KEY, folder_config_error, heldout_split, init_config, scan_data_root
from vpdr.io import sequence as seqio
from vpdr.workflow import config_errors

REPO = Path(__file__).resolve().parents[2]
SCHEMA = REPO / "workflow" / "schemas" / "config.schema.yaml"
SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))


def _frames(folder: Path, n: int, depth: bool = False, loose: bool = False) -> None:
    """n tiny frames: rgb/000000.png... (project layout, with depth/ and intrinsics.json when
    ``depth``) or loose IMG_*.png in the folder (an image folder)."""
    rng = np.random.default_rng(len(str(folder)))
    rgb = folder if loose else folder / seqio.RGB_DIR
    rgb.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        cv2.imwrite(str(rgb / (f"IMG_{i:04d}.png" if loose else seqio.frame_name(i))),
                    rng.integers(0, 255, (12, 16, 3), dtype=np.uint8))
        if depth:
            (folder / seqio.DEPTH_DIR).mkdir(exist_ok=True)
            cv2.imwrite(str(folder / seqio.DEPTH_DIR / seqio.frame_name(i)), np.full((12, 16), 800, np.uint16))
    if depth:
        seqio.write_intrinsics(folder / seqio.INTRINSICS, np.array([[20.0, 0, 7.5], [0, 20.0, 5.5], [0, 0, 1]]),
                               16, 12)


@pytest.fixture
def data(tmp_path):
    """Two categories: mug (3 image folders, colour only) and box (2 RGBD sequences + testset/)."""
    root = tmp_path / "my data"  # a space in the path, as users' folders have
    for s in ("kitchen", "desk", "shelf"):
        _frames(root / "mug" / s, 3, loose=True)
    for s in ("b1", "b2"):
        _frames(root / "box" / s, 3, depth=True)
    _frames(root / "box" / "testset", 2, loose=True)
    (root / "box" / ".thumbnails").mkdir()
    return root


def _vpdr(*args, cwd):
    script = Path(sys.executable).parent / "vpdr"
    exe = [str(script)] if script.exists() else [sys.executable, "-m", "vpdr.cli"]
    return subprocess.run([*exe, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=300)


def _dry_run(*args, cwd):
    return subprocess.run([SNAKEMAKE, "-n", "-s", str(REPO / "Snakefile"), *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def _planned(stdout: str) -> dict:
    """From a dry run's job messages: {(category, sequence): modality} reconstructed, and
    {category: training sequences} of VpDR-Net's stage 1."""
    recon = {(c, s): m for c, s, m in re.findall(r"Reconstructing (\w+)/(\S+) \((rgbd?)\)", stdout)}
    train = {}
    for c, inputs in re.findall(r"results/models/(\w+)/vpdr/stage1\.pt; Input files updated by another job: (.*)",
                                stdout):
        train[c] = sorted(re.findall(rf"results/stores/recon/{c}/(\S+?)\.zarr", inputs))
    return {"reconstruct": recon, "train": train}


def test_the_config_plans_the_dag_alone_from_another_directory(data, tmp_path):
    """init-config run from one folder writes RUN/config.yaml; Snakemake plans it from a third
    folder with --directory RUN and no other config: both categories, their modalities, the
    held-out split, testset/ not a sequence, no toy category."""
    run, elsewhere = tmp_path / "runs" / "first", tmp_path / "elsewhere"
    elsewhere.mkdir()
    r = _vpdr("init-config", data, "--out", run / "config.yaml", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert f"-d {run}" in r.stderr  # it says how to run it
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    assert config_errors(cfg, SCHEMA) == []  # complete on its own
    assert cfg[REPLACE_KEY] is True and cfg["data"] == {"source": "folder", "root": str(data), "layout": "auto"}
    assert cfg["categories"] == {
        "box": {"modality": "rgbd", "n_train_sequences": 1, "n_heldout_sequences": 1, "n_test_images": 0,
                "testset": str(data / "box" / "testset")},
        "mug": {"modality": "rgb", "n_train_sequences": 2, "n_heldout_sequences": 1, "n_test_images": 0},
    }
    r = _dry_run("-d", run, cwd=elsewhere)
    assert r.returncode == 0, r.stderr[-3000:]
    plan = _planned(r.stdout)
    assert plan["reconstruct"] == {("box", "b1"): "rgbd", ("box", "b2"): "rgbd", ("mug", "desk"): "rgb",
                                   ("mug", "kitchen"): "rgb", ("mug", "shelf"): "rgb"}
    assert plan["train"] == {"box": ["b1"], "mug": ["desk", "kitchen"]}  # the first ones in name order
    assert "ingest" in r.stdout  # the image folders are converted; car/chair appear nowhere
    assert not re.search(r"\b(car|chair)\b", r.stdout)


def test_toy_categories_merged_under_a_configfile_are_an_error_naming_both_ways_out(data, tmp_path):
    """A working directory with the toy config.yaml (as the repository is): a user config without
    replace_workflow_config gets car and chair merged in and stops naming both ways out; with
    --replace-workflow-config, or init-config's own config, only the user's categories are planned."""
    toy = tmp_path / "toy"
    toy.mkdir()
    shutil.copy(REPO / "config.yaml", toy / "config.yaml")
    mine = init_config(data)
    mine["data"]["layout"] = "project"  # no layout detection: this plan is about the categories only
    (tmp_path / "mine.yaml").write_text(yaml.safe_dump(mine))
    old = {k: v for k, v in mine.items() if k != REPLACE_KEY}  # a config written by hand, as before
    (tmp_path / "old.yaml").write_text(yaml.safe_dump(old))

    r = _dry_run("-d", toy, "--configfile", tmp_path / "old.yaml", cwd=tmp_path)
    assert r.returncode != 0
    err = r.stderr + r.stdout
    assert f"no folder {data}/<category> for categories 'car', 'chair' (folders there: box, mug)" in err
    assert f"`{REPLACE_KEY}: true`" in err and "--replace-workflow-config" in err  # way out 1
    assert "remove them from categories" in err  # way out 2
    for extra in (["--configfile", tmp_path / "old.yaml", "--replace-workflow-config"],
                  ["--configfile", tmp_path / "mine.yaml"]):
        r = _dry_run("-d", toy, *extra, cwd=tmp_path)
        assert r.returncode == 0, r.stderr[-3000:]
        assert {c for c, _ in _planned(r.stdout)["reconstruct"]} == {"box", "mug"}


def test_a_partial_config_without_config_yaml_says_to_make_a_complete_one(data, tmp_path):
    part = tmp_path / "part.yaml"
    part.write_text(yaml.safe_dump({"data": {"source": "folder", "root": str(data)},
                                    "categories": init_config(data)["categories"]}))
    r = _dry_run("-d", tmp_path / "run", "--configfile", part, cwd=tmp_path)
    assert r.returncode != 0
    err = r.stderr + r.stdout
    assert "(top level): 'seed' is a required property" in err
    assert "vpdr init-config DATA_ROOT --out FILE" in err and f"working directory {tmp_path / 'run'}" in err


def test_scan_modality_names_and_split(tmp_path, caplog):
    root = tmp_path / "d"
    _frames(root / "cup" / "a", 2, depth=True)
    _frames(root / "cup" / "b", 2)  # no depth: the category falls back to rgb, with a warning
    _frames(root / "Big Cups" / "a", 2)  # not a category name: left out, named
    (root / "empty").mkdir()  # no sequence: left out
    (root / "cup" / "notes").mkdir()  # a sequence in no known layout: kept (the DAG excludes it, with a reason)
    (root / "cup" / "notes" / "readme.txt").write_text("x")
    scans = scan_data_root(root)
    assert list(scans) == ["cup"]
    assert scans["cup"].layouts == {"a": "project", "b": "project", "notes": "unknown"}
    assert scans["cup"].depth == {"a": True, "b": False, "notes": False}
    cfg = init_config(root, heldout_fraction=0.0, seed=3)
    assert cfg["seed"] == 3 and cfg["categories"]["cup"]["modality"] == "rgb"
    assert cfg["categories"]["cup"]["n_train_sequences"] == 3 and cfg["categories"]["cup"]["n_heldout_sequences"] == 0
    text = caplog.text
    assert "'Big Cups' is not a category name" in text and f"{root / 'empty'}: left out" in text
    assert "1 of 2 sequences have depth (a)" in text and f"{root / 'cup' / 'notes'}: unknown capture layout" in text
    assert [heldout_split(n, 0.2) for n in (1, 2, 3, 5, 8, 10)] == [(1, 0), (1, 1), (2, 1), (4, 1), (6, 2), (8, 2)]
    assert heldout_split(4, 0.9) == (1, 3)  # always one left to train on
    with pytest.raises(ValueError, match="no category folder with sequences"):
        scan_data_root(root / "empty")
    with pytest.raises(ValueError, match="not a folder"):
        scan_data_root(root / "missing")


def test_folder_config_error(tmp_path):
    (tmp_path / "mug").mkdir()
    cfg = {"data": {"source": "folder", "root": str(tmp_path)}, "categories": {"mug": {}, "car": {}}}
    assert "categories 'car' (folders there: mug)" in folder_config_error(cfg)
    assert folder_config_error({**cfg, "categories": {"mug": {}}}) is None
    assert folder_config_error({**cfg, "data": {"source": "synthetic", "root": None}}) is None
    assert "data.root: not set" in folder_config_error({**cfg, "data": {"source": "folder", "root": None}})
    assert "is not a folder" in folder_config_error({**cfg, "data": {"source": "folder", "root": str(tmp_path / "x")}})


def test_cli_prints_without_out_and_never_overwrites(data, tmp_path, capsys):
    assert main(["init-config", str(data), "-q"]) == 0
    printed = capsys.readouterr().out
    assert printed.startswith("# vpdr config for the data folder")
    assert "# mug (rgb): train desk, kitchen; held out shelf" in printed
    assert yaml.safe_load(printed) == init_config(data)
    out = tmp_path / "cfg.yaml"
    out.write_text("keep me\n")
    assert main(["init-config", str(data), "--out", str(out)]) == 2
    assert "exists; give another --out or --force" in capsys.readouterr().err
    assert out.read_text() == "keep me\n"
    assert main(["init-config", str(data), "--out", str(out), "--force", "-q"]) == 0
    assert yaml.safe_load(out.read_text()) == init_config(data)
    assert main(["init-config", str(tmp_path / "nope"), "--out", str(tmp_path / "c2.yaml")]) == 2
    assert not (tmp_path / "c2.yaml").exists()
