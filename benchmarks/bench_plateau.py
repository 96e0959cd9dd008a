"""Does stage 1 leave its plateau? Stage 1's first steps with several seeds, scored on its own videos (CSV).

Run from the repository root on a finished synthetic run with oracle stores (config/learn.yaml's DAG;
its configs named the way the run was made)::

    python benchmarks/bench_plateau.py --workdir RUN --setting NAME
        --configfile config.yaml config/learn.yaml OVERLAY.yaml [--set train.far_pairs=0.5 ...]
        --seeds 0 1 ... [--stop 1000] [--n-sequences 30] [--threads 1]
        [--out benchmarks/results/plateau.csv] [--append] [--score-only]

Whether stage 1 leaves its plateau depends on the seed (README "Restarts"), so a lever that helps it
shows as a share of seeds, not as one run. Per seed, stage 1 (:func:`vpdr.train.train_stage1`, the
run's first ``--n-sequences`` oracle stores and clouds, the merged config with ``--set`` overrides)
trains the first ``--stop`` steps of its schedule, exactly what one restart of ``train.restarts``
trains before the choice (``train.restarts`` is set to 1 here). The row of a seed:

- ``restart_score``: what the restart choice reads, the median logged batch e_R^rel (deg) over the last
  quarter of the steps (:func:`vpdr.train.stage1.restart_score`; the batches as drawn, so with
  ``train.far_pairs`` more of them are far pairs);
- from the step-``--stop`` network on its own videos (eval mode, centred views, all pairs of up to 64
  frames per video; ``bench_fold.py``): ``own_e_R_rel`` (median over pairs), ``pred_rel_150_180``
  (median predicted angle of the pairs half a turn apart) and ``videos_once`` / ``_twice`` /
  ``_none`` (how many times each video's answers go round per walk-around).

``--score-only`` scores the folders a former call left (``RUN/plateau/NAME/seed<S>``) again (give
``--threads`` as they were trained: which seed leaves the plateau follows the whole floating-point
path, thread count included).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
from _bench import cpu_name, other_settings, write_csv
from bench_fold import fold_figures, own_videos
from bench_stage1_levers import merged_config

from vpdr.augment import AugmentConfig
from vpdr.config import from_dict
from vpdr.models import ModelConfig, VpDRNet
from vpdr.train import TrainConfig, train_stage1
from vpdr.train.checkpoint import load_checkpoint, save_checkpoint
from vpdr.train.stage1 import data_config, input_views, restart_score, sequence_name


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workdir", type=Path, required=True)
    ap.add_argument("--category", default="car")
    ap.add_argument("--setting", required=True, help="a name for the rows; also the runs' folder")
    ap.add_argument("--configfile", nargs="+", default=["config.yaml", "config/learn.yaml"])
    ap.add_argument("--set", nargs="*", default=[], dest="overrides", help="section.key=value overrides")
    ap.add_argument("--seeds", type=int, nargs="+", required=True)
    ap.add_argument("--stop", type=int, default=1000, help="steps of the schedule trained (a restart's)")
    ap.add_argument("--n-sequences", type=int, default=30, help="the first this many oracle stores")
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    ap.add_argument("--out", default="benchmarks/results/plateau.csv")
    ap.add_argument("--append", action="store_true", help="replace only this --setting's rows of --out")
    ap.add_argument("--score-only", action="store_true")
    a = ap.parse_args(argv)
    if a.threads:
        torch.set_num_threads(a.threads)
    cfg = merged_config(a.configfile, a.overrides + ["train.restarts=1", f"train.checkpoint_every={a.stop}"])
    model_cfg = from_dict(ModelConfig, cfg.get("model"), "model")
    train_cfg = from_dict(TrainConfig, cfg.get("train"), "train")
    aug_cfg = from_dict(AugmentConfig, cfg.get("augment"), "augment")
    if not 1 <= a.stop < train_cfg.steps:
        raise ValueError(f"--stop {a.stop}: expected within [1, train.steps = {train_cfg.steps})")
    res = a.workdir / "results"
    stores = sorted((res / "stores" / "oracle" / a.category).glob("*.zarr"))[:a.n_sequences]
    if len(stores) < a.n_sequences:
        raise ValueError(f"{res / 'stores' / 'oracle' / a.category}: {len(stores)} oracle stores, "
                         f"--n-sequences {a.n_sequences} (run the DAG first)")
    clouds = [res / "oracle_clouds" / a.category / f"{s.stem}.ply" for s in stores]
    views = data_config(model_cfg, train_cfg)
    rows = []
    for seed in a.seeds:
        run = a.workdir / "plateau" / a.setting / f"seed{seed}"
        ckpt = run / f"stage1_step{a.stop}.pt"
        seconds = float("nan")
        if not a.score_only:
            run.mkdir(parents=True, exist_ok=True)
            t = time.perf_counter()
            train_stage1(stores, run / "stage1.pt", model_cfg, train_cfg, aug_cfg, seed=seed,
                         log_csv=run / "losses.csv", clouds=clouds, stop_after=a.stop)
            seconds = time.perf_counter() - t
            # the periodic checkpoint at --stop is the network the restart choice would judge
            ck = load_checkpoint(run / "stage1.resume.pt")
            save_checkpoint(ckpt, _model(model_cfg, ck), model_cfg, ck["step"], {
                "stage": 1, "seed": seed, "sequences": [sequence_name(s) for s in stores], "input": input_views(views)})
            (run / "stage1.resume.pt").unlink()
        model = _model(model_cfg, load_checkpoint(ckpt)).eval()
        v = own_videos(model, stores, clouds, views)
        fold = fold_figures(v)
        row = {"category": a.category, "setting": a.setting, "seed": seed, "steps": a.stop,
               "schedule_steps": train_cfg.steps, "n_sequences": len(stores), "overrides": " ".join(a.overrides),
               "restart_score": restart_score(run / "losses.csv", a.stop, train_cfg.log_every),
               # the median over videos of each video's median, as stage 1's train_e_R_rel_deg
               "own_e_R_rel": float(np.median(v["e_R_rel"])),
               **{k: fold[k] for k in ("pred_rel_150_180", "videos_once", "videos_twice", "videos_none")},
               "seconds": seconds,
               "train_threads": a.threads if a.score_only else torch.get_num_threads(), "cpu": cpu_name()}
        print(row, flush=True)
        rows.append(row)
        write_csv(a.out, (other_settings(a.out, a.setting) if a.append else []) + rows)


def _model(model_cfg: ModelConfig, ck: dict) -> VpDRNet:
    model = VpDRNet(model_cfg)
    model.load_state_dict(ck["model"])
    return model


if __name__ == "__main__":
    main()
