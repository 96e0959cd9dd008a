"""Training and inference throughput of VpDR-Net -> benchmarks/results/train.csv.

Per preset (``toy``: config.yaml, what CI trains; ``bench``: config.yaml + config/bench.yaml;
``paper``: + config/paper.yaml, on request) and thread count, in a fresh subprocess each (so
``peak_rss_mb`` is that preset's):

- ``load_cold`` / ``load_warm``: data loading (vpdr.data.PairBatches: store reads, resize) with the
  frame cache off / after every frame is cached;
- ``stage1_noaug`` / ``stage1_aug``: one stage-1 optimizer step (forward, losses, backward, SGD)
  without / with the geometry-aware augmentation (its extra forward pass and the warp);
- ``stage2``: one stage-2 step (frozen forward, leave-out, Phi_pcl forward and backward);
- ``infer_b1`` / ``infer_b16``: vpdr.predict.predict_images per image, batches of 1 and 16.

``samples_per_s`` counts images (a pair is two). ``load_to_step`` = step time / loading time for
one batch, against the stage-1 step with augmentation (what runs after the warm-up; ``_noaug``:
against the step without it; ``_cpu``: in CPU seconds). The issue asks for >= 3. CPU seconds are
reported beside wall seconds because the machine may be shared: ``load_avg`` is the 1-minute load
average at the start.

Usage: ``python benchmarks/bench_train.py [--stores GLOB] [--threads 1 2] [--steps N]``.
"""

from __future__ import annotations

import argparse
import csv
import glob
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # see vpdr/cli.py: no spinning on a shared machine

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "benchmarks" / "results" / "train.csv"

# Presets as the DAG runs them: config.yaml overlaid with the preset file, as `--configfile` does.
# "paper" (ResNet-50 at 240x320) is for a GPU machine; on CPU pass `--configs paper --steps 2`.
PRESETS = {"toy": [], "bench": ["config/bench.yaml"], "paper": ["config/paper.yaml"]}
STEPS = {"toy": 10, "bench": 10, "paper": 2}


def preset(name: str) -> dict:
    """The merged config of a preset: its ``model`` section and ``train.batch_size``."""
    import yaml
    from snakemake.utils import update_config

    cfg = yaml.safe_load((REPO / "config.yaml").read_text())
    for extra in PRESETS[name]:
        update_config(cfg, yaml.safe_load((REPO / extra).read_text()))
    return {"model": cfg.get("model", {}), "batch_size": cfg["train"]["batch_size"]}


def _timed(fn, n: int):
    """(wall s, cpu s) per call, median over n calls after one warm-up call."""
    fn(0)
    walls, cpus = [], []
    for i in range(1, n + 1):
        w, c = time.perf_counter(), time.process_time()
        fn(i)
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return float(sorted(walls)[n // 2]), float(sorted(cpus)[n // 2])


def worker(name: str, threads: int, stores: list[str], steps: int) -> list[dict]:
    import numpy as np
    import torch

    from vpdr.augment import AugmentConfig
    from vpdr.config import from_dict
    from vpdr.data import DataConfig, PairBatches
    from vpdr.losses import ScaleTracker
    from vpdr.models import ModelConfig, VpDRNet
    from vpdr.predict import predict_images
    from vpdr.train import TrainConfig
    from vpdr.train.loop import make_optimizer
    from vpdr.train.stage1 import sequence_name, stage1_step
    from vpdr.train.stage2 import stage2_step

    torch.set_num_threads(threads)
    spec = preset(name)
    mc = from_dict(ModelConfig, spec["model"], "model")
    B = spec["batch_size"]
    cfg = TrainConfig(batch_size=B, augment_warmup=0)
    names = [sequence_name(s) for s in stores]
    rows = []

    def row(kind, per_call, images):
        wall, cpu = per_call
        rows.append({"config": name, "threads": threads, "kind": kind, "images_per_call": images,
                     "wall_s": round(wall, 4), "cpu_s": round(cpu, 4),
                     "samples_per_s": round(images / wall, 2)})

    cold = PairBatches(stores, DataConfig(mc.height, mc.width, B, cache_mb=0), seed=0, n_steps=10**6)
    row("load_cold", _timed(lambda i: cold[i], steps), 2 * B)
    warm = PairBatches(stores, DataConfig(mc.height, mc.width, B), seed=0, n_steps=10**6)
    for si, n in enumerate(warm.n_frames):
        for f in range(n):
            warm.frame_input(si, f)
    row("load_warm", _timed(lambda i: warm[i], steps), 2 * B)

    torch.manual_seed(0)
    model = VpDRNet(mc)
    params = [p for n, p in model.named_parameters() if not n.startswith("pcl.")]
    opt = make_optimizer(params, cfg)
    scale = ScaleTracker()
    batches = [warm[i] for i in range(steps + 1)]

    def s1(i, aug):
        b = batches[i]
        seqs = [names[j] for j in b["seq"].tolist()]
        loss, _ = stage1_step(model, b, seqs, scale, cfg, AugmentConfig(enabled=aug), 0, i)
        opt.zero_grad()
        loss.backward()
        opt.step()

    model.train()
    row("stage1_noaug", _timed(lambda i: s1(i, False), steps), 2 * B)
    row("stage1_aug", _timed(lambda i: s1(i, True), steps), 2 * B)
    model.eval()
    model.pcl.train()
    clouds = [np.random.default_rng(0).normal(size=(4000, 3)) for _ in stores]
    opt2 = make_optimizer(model.pcl.parameters(), cfg.replace(optimizer="adam", lr=1e-3))

    def s2(i):
        loss, _ = stage2_step(model, batches[i], clouds, names, scale, cfg, 0, i)
        opt2.zero_grad()
        loss.backward()
        opt2.step()

    row("stage2", _timed(s2, steps), 2 * B)
    images = [np.ascontiguousarray((b["image"][0, 0].permute(1, 2, 0).numpy() * 255).astype(np.uint8))
              for b in batches[:16]]
    row("infer_b1", _timed(lambda i: predict_images(model, images[i % 16][None], None), steps), 1)
    w, c = _timed(lambda i: predict_images(model, np.stack(images), None), max(3, steps // 4))
    row("infer_b16", (w, c), 16)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    step = {r["kind"]: r for r in rows}
    for r in rows:
        r["peak_rss_mb"] = round(peak, 1)
        if r["kind"].startswith("load"):  # how many times faster loading is than the step it feeds
            r["load_to_step"] = round(step["stage1_aug"]["wall_s"] / r["wall_s"], 2)
            r["load_to_step_noaug"] = round(step["stage1_noaug"]["wall_s"] / r["wall_s"], 2)
            r["load_to_step_cpu"] = round(step["stage1_aug"]["cpu_s"] / max(r["cpu_s"], 1e-9), 2)
    return rows


def _tiny_store() -> list[str]:
    """A 240x320 synthetic car sequence when no oracle store exists yet (first run of a clone)."""
    from vpdr.synth import SynthConfig, generate_sequence, write_oracle_store

    root = Path(tempfile.mkdtemp(prefix="bench_train_"))
    cfg = SynthConfig(n_frames=(30, 30), max_step_deg=0.0)
    generate_sequence("car", 0, root / "seq", root / "gt", cfg, seed=0)
    store = write_oracle_store(root / "seq", root / "gt", root / "car.zarr", "car", "seq000", "rgb", 0)
    return [str(store)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stores", default=str(REPO / "results/stores/oracle/*/*.zarr"),
                    help="glob of training stores (default: the oracle stores)")
    ap.add_argument("--configs", nargs="+", default=["toy", "bench"], choices=list(PRESETS))
    ap.add_argument("--threads", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--steps", type=int, default=None,
                    help="timed calls per measurement, median reported (default: STEPS)")
    ap.add_argument("--worker", nargs=2, metavar=("CONFIG", "THREADS"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    stores = sorted(glob.glob(args.stores))
    if args.worker:
        print(json.dumps(worker(args.worker[0], int(args.worker[1]), json.loads(os.environ["BENCH_STORES"]),
                                args.steps)))
        return
    if not stores:
        stores = _tiny_store()
    rows = []
    for name in args.configs:
        for t in args.threads:
            load = os.getloadavg()[0]
            steps = args.steps or STEPS[name]
            cmd = [sys.executable, __file__, "--worker", name, str(t), "--steps", str(steps)]
            env = {**os.environ, "BENCH_STORES": json.dumps(stores)}
            r = subprocess.run(cmd, capture_output=True, text=True, env=env)
            if r.returncode != 0:
                sys.exit(f"bench_train worker {name}/{t} failed:\n{r.stderr[-3000:]}")
            for row in json.loads(r.stdout.strip().splitlines()[-1]):
                rows.append({**row, "load_avg": round(load, 1), "n_stores": len(stores)})
                print(row, flush=True)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    keys = ["config", "threads", "kind", "images_per_call", "wall_s", "cpu_s", "samples_per_s",
            "load_to_step", "load_to_step_noaug", "load_to_step_cpu", "peak_rss_mb", "load_avg", "n_stores"]
    with OUT.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
