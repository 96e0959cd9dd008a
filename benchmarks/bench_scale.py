"""Scale figures (issue 8, item 5): DAG planning time and the training loader's memory.

1. `snakemake -n` planning time for 10, 100 and 1000 synthetic sequences per category (2 categories;
   the 1000-sequence dry run must take under 30 s), same setup as bench_dag.py.
2. Peak RSS growth of vpdr.data.PairBatches iterating 50 batches over 10 vs 100 small stores
   (written with vpdr.io.write_store), each case in a fresh process; must not grow with the number
   of sequences. Measured with the frame cache off (cache_mb=0), small (16) and at its default
   (256): the cache is bounded by cache_mb, so it fills up to that bound when more distinct frames
   are drawn (more sequences), and no further.

Writes benchmarks/results/scale.csv: kind, n_sequences, setting, value, unit, note.

    nice .venv/bin/python benchmarks/bench_scale.py            # everything (~2-3 min on 2 cores)
    nice .venv/bin/python benchmarks/bench_scale.py --dag-only
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))


def plan_time(n: int) -> dict:
    """Wall and CPU seconds and job count of `snakemake -n` with n sequences per category (10% held
    out). CPU seconds are reported too: on a shared machine the wall time includes waiting for a core."""
    with tempfile.TemporaryDirectory() as tmp:
        cfg = yaml.safe_load((REPO / "config.yaml").read_text())
        for c in cfg["categories"].values():
            c["n_train_sequences"], c["n_heldout_sequences"] = n - max(1, n // 10), max(1, n // 10)
        p = Path(tmp) / "cfg.yaml"
        p.write_text(yaml.safe_dump(cfg))
        t = time.perf_counter()
        c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        r = subprocess.run([SNAKEMAKE, "all", "-n", "-s", str(REPO / "Snakefile"), "--directory", tmp,
                            "--configfile", str(p), "--quiet", "rules"], capture_output=True, text=True)
        dt = time.perf_counter() - t
        c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (c1.ru_utime - c0.ru_utime) + (c1.ru_stime - c0.ru_stime)
        if r.returncode != 0:
            raise RuntimeError(r.stderr[-2000:])
        m = re.search(r"^total\s+(\d+)", r.stdout + r.stderr, re.M)
        return {"jobs": int(m.group(1)) if m else -1, "seconds": dt, "cpu_seconds": cpu}


# Runs in a fresh interpreter: RSS before and the peak while iterating 50 batches.
_LOADER_CHILD = r"""
import json, sys, resource
from pathlib import Path
import torch
from vpdr.data.pairs import DataConfig, PairBatches
torch.set_num_threads(1)
def rss_mb():
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
stores, cache_mb, n_batches = json.loads(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
ds = PairBatches(stores, DataConfig(cache_mb=cache_mb), seed=0, n_steps=n_batches)
ds[0]  # first batch: imports and lazy initialisation, not growth
before = rss_mb()
peak = before
for step in range(1, n_batches):
    ds[step]
    peak = max(peak, rss_mb())
print(json.dumps({"rss_before_mb": before, "rss_peak_mb": peak, "open_stores": len(ds._open),
                  "cached_frames": len(ds._cache)}))
"""


def write_stores(root: Path, n: int, n_frames=12, H=120, W=160) -> list[str]:
    import numpy as np

    from vpdr.io import SequenceData, write_store

    rng = np.random.default_rng(0)
    paths = []
    for i in range(n):
        d = SequenceData(
            K=np.tile(np.array([[100.0, 0, W / 2], [0, 100.0, H / 2], [0, 0, 1]]), (n_frames, 1, 1)),
            R=np.tile(np.eye(3), (n_frames, 1, 1)), T=rng.normal(size=(n_frames, 3)),
            D=rng.uniform(1, 2, size=(n_frames, H, W)).astype(np.float32),
            D_conf=np.ones((n_frames, H, W), np.float32),
            images=rng.integers(0, 255, size=(n_frames, H, W, 3), dtype=np.uint8),
            frame_ids=np.arange(n_frames), category="car", sequence=f"seq{i:03d}", source="colmap",
            units="sfm-units")
        paths.append(str(write_store(root / f"seq{i:03d}.zarr", d)))
    return paths


def loader_memory(stores: list[str], cache_mb: float, n_batches: int = 50) -> dict:
    r = subprocess.run([sys.executable, "-c", _LOADER_CHILD, json.dumps(stores), str(cache_mb),
                        str(n_batches)], capture_output=True, text=True, cwd=REPO)
    if r.returncode != 0:
        raise RuntimeError(r.stderr[-2000:])
    return json.loads(r.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--dag-only", action="store_true")
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000])
    args = ap.parse_args()
    rows = []
    for n in args.sizes:
        r = plan_time(n)
        note = f"snakemake -n all, 2 categories, {r['jobs']} jobs" + (" (limit 30 s)" if n == 1000 else "")
        rows.append({"kind": "dag_plan_wall", "n_sequences": n, "setting": "",
                     "value": round(r["seconds"], 2), "unit": "s", "note": note})
        rows.append({"kind": "dag_plan_cpu", "n_sequences": n, "setting": "",
                     "value": round(r["cpu_seconds"], 2), "unit": "s", "note": note})
        print(rows[-2:], flush=True)
    if not args.dag_only:
        with tempfile.TemporaryDirectory() as tmp:
            stores = write_stores(Path(tmp), 100)
            for cache_mb in (0.0, 16.0, 256.0):
                for n in (10, 100):
                    m = loader_memory(stores[:n], cache_mb)
                    rows.append({"kind": "loader_rss_growth", "n_sequences": n,
                                 "setting": f"cache_mb={cache_mb:g}",
                                 "value": round(m["rss_peak_mb"] - m["rss_before_mb"], 1), "unit": "MB",
                                 "note": f"50 batches of 8 pairs at 60x80 from 12-frame 120x160 stores; "
                                         f"rss_before {m['rss_before_mb']:.0f} MB; open stores "
                                         f"{m['open_stores']}; cached frames {m['cached_frames']}"})
                    print(rows[-1], flush=True)
    out = REPO / "benchmarks" / "results" / "scale.csv"
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


if __name__ == "__main__":
    main()
