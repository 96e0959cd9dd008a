"""The whole toy DAG, run once per test session and shared by the tests that read its results."""

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))


@pytest.fixture(scope="session")
def toy_run(tmp_path_factory):
    work = tmp_path_factory.mktemp("toy_dag")
    cmd = [SNAKEMAKE, "-j2", "-s", str(REPO / "Snakefile"), "--directory", str(work),
           "--configfile", str(REPO / "config.yaml"), "--keep-going", "all", "--quiet", "progress"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=3600)
    if r.returncode != 0:
        logs = "\n".join(f"--- {p}\n{p.read_text()[-1500:]}" for p in sorted((work / "logs").rglob("*.log"))
                         if "Error" in p.read_text() or "Traceback" in p.read_text())
        pytest.fail(f"toy DAG failed (rc {r.returncode}):\n{r.stderr[-4000:]}\n{logs}")
    return work
