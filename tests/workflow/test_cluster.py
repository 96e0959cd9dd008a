"""The job scripts are independent: the same small part of the DAG run locally and through the
cluster-generic executor (workflow/profiles/generic: every job a separate detached process started
by submit.sh, like qsub/sbatch would) gives equal results.

Tiny: one car sequence of 6 frames at 60x80 -> synth_sequence, extract_frames, oracle_store
(3 jobs per run). ~60 s on 2 shared cores, hence `slow`.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from vpdr.io import read_store

REPO = Path(__file__).resolve().parents[2]
SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))
TARGETS = ["results/stores/oracle/car/seq000.zarr", "results/frames/car/seq000"]
TINY = {
    "categories": {"car": {"modality": "rgb", "n_train_sequences": 1, "n_heldout_sequences": 0,
                           "n_test_images": 0, "synth": {"max_step_deg": 0}}},
    "synth": {"n_frames": [6, 6], "height": 60, "width": 80},
}


def _run(workdir: Path, profile: str, tiny: Path) -> subprocess.CompletedProcess:
    workdir.mkdir()
    cmd = ["nice", SNAKEMAKE, *TARGETS, "-s", str(REPO / "Snakefile"), "--directory", str(workdir),
           "--configfile", str(REPO / "config.yaml"), str(tiny),
           "--profile", str(REPO / "workflow" / "profiles" / profile)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    return r


@pytest.mark.slow
def test_generic_cluster_equals_local(tmp_path):
    tiny = tmp_path / "tiny.yaml"
    tiny.write_text(yaml.safe_dump(TINY))
    local, cluster = tmp_path / "local", tmp_path / "cluster"
    _run(local, "local", tiny)
    r = _run(cluster, "generic", tiny)

    # Every job went through submit.sh as its own process and finished with status 0.
    spool = cluster / ".snakemake" / "generic-spool"
    rcs = sorted(spool.glob("*.rc"))
    assert len(rcs) == 3, r.stderr[-3000:]
    assert [p.read_text().strip() for p in rcs] == ["0"] * 3
    pids = {p.read_text().strip() for p in spool.glob("*.pid")}
    assert len(pids) == 3
    assert r.stderr.count("with external jobid") == 3

    a = read_store(local / TARGETS[0])
    b = read_store(cluster / TARGETS[0])
    assert a.images.shape == (6, 60, 80, 3)
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y, err_msg=f.name)
        else:
            assert x == y, f.name

    # Extracted frames: same files with the same bytes.
    fa = sorted(p.relative_to(local / TARGETS[1]) for p in (local / TARGETS[1]).rglob("*") if p.is_file())
    fb = sorted(p.relative_to(cluster / TARGETS[1]) for p in (cluster / TARGETS[1]).rglob("*") if p.is_file())
    assert fa == fb and len(fa) >= 7  # intrinsics.json, frames.parquet, 6 images
    for rel in fa:
        assert (local / TARGETS[1] / rel).read_bytes() == (cluster / TARGETS[1] / rel).read_bytes(), rel


def test_slurm_profile_plans_the_whole_dag_with_the_real_plugin(tmp_path):
    """The slurm profile loads with snakemake-executor-plugin-slurm (pinned) and plans every job of the
    toy DAG, as the local profile does (a dry run: no SLURM here, so no job is submitted)."""
    pytest.importorskip("snakemake_executor_plugin_slurm", reason="snakemake-executor-plugin-slurm not installed")

    def plan(profile: str) -> dict[str, int]:
        (tmp_path / profile).mkdir()
        r = subprocess.run([SNAKEMAKE, "all", "-n", "-s", str(REPO / "Snakefile"), "--directory",
                            str(tmp_path / profile), "--configfile", str(REPO / "config.yaml"),
                            "--profile", str(REPO / "workflow" / "profiles" / profile)],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr[-3000:]
        counts = {}
        for line in (r.stdout + r.stderr).splitlines():  # the "Job stats" table: rule, count
            parts = line.split()
            if len(parts) == 2 and parts[1].isdigit() and not line.startswith(" "):
                counts[parts[0]] = int(parts[1])
        return counts

    slurm, local = plan("slurm"), plan("local")
    assert slurm == local and slurm["total"] > 20 and slurm["train_stage1"] >= 1
