"""Which part of stage 1 stops it fitting its own pairs? Stage 1 with some options changed (CSV).

Run from the repository root on a finished synthetic run with oracle stores (config/learn.yaml's
DAG; its configs named the way the run was made)::

    python benchmarks/bench_stage1_levers.py --workdir RUN --setting NAME
        --configfile config.yaml config/learn.yaml OVERLAY.yaml
        [--set train.w_T=0 augment.enabled=false model.depth_branch=false ...]
        [--steps 1000] [--seed 0] [--out benchmarks/results/stage1_levers.csv] [--append] [--score-only]

The frozen-feature probe (``bench_relative_probe.py``) fits the training pairs with stage 1's loss
and batch where stage 1 itself stays at ~90 deg. This script trains the real stage 1
(:func:`vpdr.train.train_stage1`, the run's stores and fused clouds) with ``--set`` overrides of the
merged config, so the probe's differences can be moved into stage 1 one at a time. Per setting:

- ``batch_e_R_rel_first``/``_last``: median of the logged batches' e_R^rel (deg) over the first and
  last 20% of the steps (the pairs' fit as trained, training mode, augmented views);
- ``train_e_R_rel``: median over training sequences of the checkpoint's own e_R^rel (eval mode,
  centred crops);
- ``seed_chosen``, ``restart_scores``: with ``train.restarts``, the seed the run went on with and
  each restart's ``seed:score`` (median batch e_R^rel over the last quarter of its steps);
- the probe's figures on its crops (true mask box x1.1, 96x128 as the network's input): training
  pairs, training frames after one rotation, held-out frames, single images (also with the posest
  protocol), cross-sequence e_R^rel of held-out frames, the spread of per-sequence gauges, flip rates.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
import yaml
from _bench import cpu_name, other_settings, write_csv
from bench_relative_probe import load_frames, scores
from snakemake.utils import update_config

from vpdr.augment import AugmentConfig
from vpdr.config import from_dict
from vpdr.models import ModelConfig
from vpdr.train import TrainConfig, train_stage1
from vpdr.train.checkpoint import load_model
from vpdr.train.loop import read_loss_csv


def merged_config(files, overrides) -> dict:
    """Config files deep-merged in order (Snakemake's own merge of ``--configfile``), then
    ``section.key=value`` overrides (values parsed as YAML)."""
    cfg: dict = {}
    for f in files:
        update_config(cfg, yaml.safe_load(Path(f).read_text()) or {})
    for o in overrides:
        key, sep, value = o.partition("=")
        if not sep or "." not in key:
            raise ValueError(f"--set {o!r}: expected section.key=value, e.g. train.w_T=0")
        section, field = key.split(".", 1)
        cfg.setdefault(section, {})[field] = yaml.safe_load(value)
    return cfg


@torch.no_grad()
def predict_rotations(model, images: np.ndarray) -> np.ndarray:
    """(N, 3, 3) predicted R of (N, H, W, 3) uint8 crops at the network's input size (eval mode)."""
    model.eval()
    out = []
    for b in range(0, len(images), 64):
        x = torch.from_numpy(images[b:b + 64]).permute(0, 3, 1, 2).float() / 255.0
        out.append(model(x)["R"].double().numpy())
    return np.concatenate(out)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workdir", type=Path, required=True)
    ap.add_argument("--category", default="car")
    ap.add_argument("--setting", required=True, help="a name for the row; also the run's folder")
    ap.add_argument("--configfile", nargs="+", default=["config.yaml", "config/learn.yaml"])
    ap.add_argument("--set", nargs="*", default=[], dest="overrides", help="section.key=value overrides")
    ap.add_argument("--steps", type=int, help="train.steps (default: the config's)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="benchmarks/results/stage1_levers.csv")
    ap.add_argument("--append", action="store_true", help="replace only this --setting's rows of --out")
    ap.add_argument("--score-only", action="store_true",
                    help="score the run's existing stage1.pt and losses.csv without training (seconds left empty)")
    a = ap.parse_args(argv)
    cfg = merged_config(a.configfile, a.overrides + ([f"train.steps={a.steps}"] if a.steps else []))
    model_cfg = from_dict(ModelConfig, cfg.get("model"), "model")
    train_cfg = from_dict(TrainConfig, cfg.get("train"), "train")
    aug_cfg = from_dict(AugmentConfig, cfg.get("augment"), "augment")
    res = a.workdir / "results"
    stores = sorted((res / "stores" / "oracle" / a.category).glob("*.zarr"))
    if not stores:
        raise ValueError(f"{res / 'stores' / 'oracle' / a.category}: no oracle stores (run the DAG first)")
    clouds = [res / "oracle_clouds" / a.category / f"{s.stem}.ply" for s in stores]
    run = a.workdir / "levers" / a.setting
    run.mkdir(parents=True, exist_ok=True)
    out = run / "stage1.pt"
    if a.score_only:
        if not out.exists():
            raise FileNotFoundError(f"{out}: no checkpoint to score; run without --score-only to train it")
        seconds = float("nan")
    else:
        t = time.perf_counter()
        train_stage1(stores, out, model_cfg, train_cfg, aug_cfg, seed=a.seed, log_csv=run / "losses.csv",
                     clouds=clouds)
        seconds = time.perf_counter() - t
    log = read_loss_csv(run / "losses.csv")
    n = len(log["step"])
    k = max(1, n // 5)
    model, ck = load_model(out)
    d = load_frames(a.workdir, a.category)
    P = predict_rotations(model, d["images"])
    row = {"category": a.category, "setting": a.setting, "seed": a.seed, "steps": train_cfg.steps,
           "overrides": " ".join(a.overrides),
           "batch_e_R_rel_first": float(np.median(log["e_R_rel_deg_med"][:k])),
           "batch_e_R_rel_last": float(np.median(log["e_R_rel_deg_med"][-k:])),
           "train_e_R_rel": float(np.median(list(ck["train_e_R_rel_deg"].values())))
           if ck.get("train_e_R_rel_deg") else float("nan"),
           # with train.restarts: the seed stage 1 went on with and every restart's score (its batches)
           "seed_chosen": ck.get("seed", a.seed),
           "restart_scores": " ".join(f"{k}:{v:.1f}" for k, v in ck.get("restarts", {}).items()),
           **scores(P, d), "seconds": seconds, "cpu": cpu_name()}
    print(row, flush=True)
    write_csv(a.out, (other_settings(a.out, a.setting) if a.append else []) + [row])


if __name__ == "__main__":
    main()
