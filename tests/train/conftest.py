"""Toy training data and one shared stage-1 / stage-2 training run for the tests of vpdr.train.

The store is a real synthetic walk-around (vpdr.synth) rendered directly at the network's input
size and written as an oracle store (ground truth in a random per-sequence gauge with an SfM-like
scale), so no test waits for 240x320 rendering. Its GT cloud is the instance's surface samples
moved into the store's gauge (y = lambda R_h^T (x - t_h)).
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from vpdr.augment import AugmentConfig
from vpdr.models import ModelConfig
from vpdr.synth import SynthConfig, render_oracle_sequence
from vpdr.train import TrainConfig, train_stage1, train_stage2

# The network and schedule of the shared run: the toy recommendation (config.yaml model:/train:,
# TrainConfig's defaults: SGD lr 0.01, w_T 0.1, the last 20% of the steps at lr 0.001) with a shorter
# schedule. Measured on this store (median e_R^rel over its 276 pairs, eval mode): 2.7 deg after 400
# steps (w_T 1: 2.7-3.1 deg, seeds 0 and 1; 5.3 deg with augmentation from step 150), but 7-35 deg,
# oscillating, between steps 150 and 320 before the learning rate drops.
TOY_MODEL = dict(depth_channels=(16, 8))
STAGE1 = dict(steps=400, batch_size=8, optimizer="sgd", lr=0.01, decay_last=0.2, augment_warmup=200,
              checkpoint_every=200, log_every=5)
STAGE2 = dict(steps_stage2=60, lr_stage2=0.001, optimizer_stage2="adam", gt_points=1024)


def make_toy_store(root: Path, category: str = "car", index: int = 0, frames: int = 24, height: int = 60,
                   width: int = 80, seed: int = 0) -> tuple[Path, Path]:
    """Render one sequence and write its oracle store and GT cloud (store gauge). Returns (store, cloud)."""
    cfg = SynthConfig(height=height, width=width, n_frames=(frames, frames), max_step_deg=0.0, gt_points=4000)
    return render_oracle_sequence(root, category, index, cfg, seed=seed)


@pytest.fixture(scope="session")
def toy_data(tmp_path_factory):
    """(store, cloud) of one 24-frame car sequence at 60x80."""
    return make_toy_store(tmp_path_factory.mktemp("toy"))


@pytest.fixture(scope="session")
def trained(tmp_path_factory, toy_data):
    """The shared run: stage 1 then stage 2 on the toy store (~2 CPU minutes, one thread).

    Returns a dict: store, cloud, model_cfg, cfg, aug_cfg, stage1, stage2 (checkpoint paths), log1,
    log2 (loss CSVs).
    """
    store, cloud = toy_data
    out = tmp_path_factory.mktemp("run")
    model_cfg = ModelConfig(**TOY_MODEL)
    cfg = TrainConfig(**STAGE1, **STAGE2)
    aug_cfg = AugmentConfig()
    # One thread: with other jobs on the machine, two OpenMP threads spin-wait for each other (measured
    # 10x slower than one thread at load ~10 on 2 cores).
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    s1 = train_stage1([store], out / "stage1.pt", model_cfg, cfg, aug_cfg, seed=0, log_csv=out / "stage1.csv")
    s2 = train_stage2([store], [cloud], s1, out / "stage2.pt", cfg, seed=0, log_csv=out / "stage2.csv")
    torch.set_num_threads(threads)
    return {"store": store, "cloud": cloud, "model_cfg": model_cfg, "cfg": cfg, "aug_cfg": aug_cfg,
            "stage1": s1, "stage2": s2, "log1": out / "stage1.csv", "log2": out / "stage2.csv", "dir": out}
