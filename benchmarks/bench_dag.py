"""DAG planning time (`snakemake -n`) for 10, 100 and 1000 synthetic sequences per category.

Writes benchmarks/results/dag.csv: n_sequences, jobs, seconds. (Issue: the 1000-sequence dry run
must take under 30 s.)

    .venv/bin/python benchmarks/bench_dag.py
"""

from __future__ import annotations

import csv
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))


def main(sizes=(10, 100, 1000)) -> None:
    out = REPO / "benchmarks" / "results" / "dag.csv"
    out.parent.mkdir(parents=True, exist_ok=True)
    rows = []
    for n in sizes:
        with tempfile.TemporaryDirectory() as tmp:
            cfg = yaml.safe_load((REPO / "config.yaml").read_text())
            for c in cfg["categories"].values():
                c["n_train_sequences"], c["n_heldout_sequences"] = n - max(1, n // 10), max(1, n // 10)
            p = Path(tmp) / "cfg.yaml"
            p.write_text(yaml.safe_dump(cfg))
            t = time.perf_counter()
            r = subprocess.run([SNAKEMAKE, "-n", "-s", str(REPO / "Snakefile"), "--directory", tmp,
                                "--configfile", str(p), "--quiet", "rules", "all"],
                               capture_output=True, text=True)
            dt = time.perf_counter() - t
            if r.returncode != 0:
                raise RuntimeError(r.stderr[-2000:])
            m = re.search(r"^total\s+(\d+)", r.stdout + r.stderr, re.M)
            rows.append({"sequences_per_category": n, "jobs": int(m.group(1)) if m else -1,
                         "seconds": round(dt, 2)})
            print(rows[-1], flush=True)
    with out.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


if __name__ == "__main__":
    main()
