"""Stage 1's restarts (``train.restarts``): several seeds start, the one that fits its own training
pairs best goes on, and what it goes on to is exactly that seed's plain run."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vpdr.augment import AugmentConfig
from vpdr.models import ModelConfig
from vpdr.train import TrainConfig, load_checkpoint, train_stage1
from vpdr.train.loop import read_loss_csv
from vpdr.train.stage1 import restart_score, restart_seeds, restart_window

# test_resume.py's small network and schedule: every piece of state takes part (augmentation from
# step 4, a plateau window, the late learning-rate drop at step 18, after the restarts' 10 steps)
MODEL = ModelConfig(height=30, width=40, base_width=8, hc_channels=16, vp_channels=(16, 16, 16),
                    depth_channels=(8, 8), pcl_branch=False)
CFG = dict(steps=24, batch_size=2, checkpoint_every=8, log_every=1, augment_warmup=4, plateau_window=5,
           plateau_patience=0, decay_last=0.25, monitor_frames=8)


@pytest.fixture
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # the same floating-point operations in both runs
    yield
    torch.set_num_threads(threads)


def test_restarts_go_on_with_the_best_fit_and_equal_its_plain_run(toy_data, tmp_path, one_thread):
    store, _ = toy_data
    cfg = TrainConfig(**CFG, restarts=3, restart_steps=10)
    out = train_stage1([store], tmp_path / "r.pt", MODEL, cfg, AugmentConfig(), seed=5, log_csv=tmp_path / "r.csv")
    ck = load_checkpoint(out)
    scores = ck["restarts"]
    assert list(scores) == restart_seeds(5, 3) and len(set(scores)) == 3
    # each score is the median batch e_R^rel of steps 8-9 (the last quarter) of that restart's own log
    for k, score in enumerate(scores.values()):
        log = read_loss_csv(tmp_path / f"r.restart{k}.csv")
        assert log["step"].tolist() == list(range(10))
        assert score == pytest.approx(float(np.median(log["e_R_rel_deg_med"][8:10])))
        assert not (tmp_path / f"r.restart{k}.pt").exists()  # restart checkpoints are removed at the end
    assert len(set(scores.values())) > 1, "the seeds' restarts fit their pairs alike: nothing to choose"
    assert ck["seed"] == min(scores, key=scores.get) and ck["step"] == 24
    # the chosen restart's 10 steps are not trained again: its log rows, wall-clock seconds included,
    # open the run's log
    chosen = list(scores).index(ck["seed"])
    kept = (tmp_path / f"r.restart{chosen}.csv").read_text().splitlines()
    assert (tmp_path / "r.csv").read_text().splitlines()[:11] == kept

    # the plain run of the chosen seed (no restarts) ends with the same weights, bitwise, and the same log
    plain = train_stage1([store], tmp_path / "p.pt", MODEL, TrainConfig(**CFG), AugmentConfig(), seed=ck["seed"],
                         log_csv=tmp_path / "p.csv")
    P = load_checkpoint(plain)
    assert P["restarts"] == {} and P["seed"] == ck["seed"]
    different = [k for k in P["model"] if not torch.equal(P["model"][k], ck["model"][k])]
    assert not different, f"the continuation is not the chosen seed's run: {different[:5]}"
    assert P["scale"] == ck["scale"]
    a, b = read_loss_csv(tmp_path / "r.csv"), read_loss_csv(tmp_path / "p.csv")
    for col in ("step", "lr", "loss", "loss_R", "e_R_rel_deg_med"):
        np.testing.assert_array_equal(a[col], b[col])


def test_restart_window_always_holds_a_logged_step(tmp_path):
    # the last quarter of 10 steps is steps 8-9; with a row every 5 steps the window widens to 5-9
    assert restart_window(10) == (8, 10) and restart_window(10, log_every=5) == (5, 10)
    csv = tmp_path / "r.csv"
    csv.write_text("step,e_R_rel_deg_med\n0,90.0\n5,40.0\n")
    assert restart_score(csv, 10, log_every=5) == 40.0


@pytest.mark.parametrize("restart_steps", [0, 24])
def test_restarts_need_restart_steps_within_the_schedule(restart_steps):
    with pytest.raises(ValueError, match="train.restart_steps"):
        TrainConfig(steps=24, restarts=2, restart_steps=restart_steps)


@pytest.mark.parametrize("kw", [dict(first_sequences=-1), dict(first_sequences=2, first_sequences_steps=25),
                                dict(first_sequences=2), dict(first_sequences_steps=12)])
def test_first_sequences_curriculum_must_lie_within_the_schedule(kw):
    with pytest.raises(ValueError, match="train.first_sequences"):
        TrainConfig(steps=24, **kw)


def test_first_sequences_and_far_pairs_reach_stage_1s_loader_only():
    """train.first_sequences and train.far_pairs reach stage 1's pair loader, not stage 2's."""
    from vpdr.models import ModelConfig
    from vpdr.train.stage1 import data_config

    cfg = TrainConfig(steps=24, first_sequences=2, first_sequences_steps=12, far_pairs=0.5, far_pair_deg=150.0)
    views = data_config(ModelConfig(), cfg)
    assert (views.first_sequences, views.first_sequences_steps) == (2, 12)
    assert (views.far_pairs, views.far_pair_deg) == (0.5, 150.0)
    views = data_config(ModelConfig(), cfg, curriculum=False)
    assert (views.first_sequences, views.first_sequences_steps, views.far_pairs) == (0, 0, 0.0)
