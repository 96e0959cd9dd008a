"""A training killed (SIGKILL) after a periodic checkpoint and resumed ends with the same weights as
an uninterrupted run with the same seed -- bitwise: every random draw derives from (seed, step) and
the checkpoint holds the rest (weights, batch-norm statistics, optimizer and scheduler state, the
plateau window, the scale tracker). All runs are subprocesses with the same thread count, so they
perform the same floating-point operations in the same order."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import torch

from vpdr.train import load_checkpoint

SCRIPT = textwrap.dedent("""
    import sys, time, torch
    from vpdr.augment import AugmentConfig
    from vpdr.models import ModelConfig
    from vpdr.train import TrainConfig, train_stage1, train_stage2
    import vpdr.train.stage1 as s1, vpdr.train.stage2 as s2
    torch.set_num_threads(1)
    stages, store, cloud, out, slow_stage = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5]
    # a small network and few steps; augmentation on from step 4 and a plateau window so that every
    # piece of state (augmentation draws, scale tracker, scheduler, late lr decay) takes part
    model = ModelConfig(height=30, width=40, base_width=8, hc_channels=16, vp_channels=(16, 16, 16),
                        depth_channels=(8, 8), pcl_width=32, n_support=64, pcl_points_train=(50, 200),
                        pcl_points_test=100)
    cfg = TrainConfig(steps=24, steps_stage2=24, batch_size=2, checkpoint_every=8, log_every=1,
                      augment_warmup=4, plateau_window=5, plateau_patience=0, decay_last=0.25, gt_points=128)
    if slow_stage != "0":  # slow the steps of that stage so that the parent can kill it between checkpoints
        mod, name = (s1, "stage1_step") if slow_stage == "1" else (s2, "stage2_step")
        fn = getattr(mod, name)
        def slow(*a, **k):
            time.sleep(0.15)
            return fn(*a, **k)
        setattr(mod, name, slow)
    if "1" in stages:
        train_stage1([store], out + "/s1.pt", model, cfg, AugmentConfig(), seed=5, log_csv=out + "/s1.csv")
    if "2" in stages:
        train_stage2([store], [cloud], out + "/s1.pt", out + "/s2.pt", cfg, seed=5, log_csv=out + "/s2.csv")
""")


def _run(args):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.Popen([sys.executable, "-c", SCRIPT, *map(str, args)], env=env, stderr=subprocess.PIPE)


def _kill_after_checkpoint(args, resume_file, timeout=300) -> int:
    """Run, SIGKILL the process once ``resume_file`` appears; returns the step it holds."""
    p = _run(args)
    t0 = time.time()
    while not resume_file.exists():
        if p.poll() is not None:
            err = p.stderr.read().decode()[-2000:]
            raise AssertionError(f"training ended before its periodic checkpoint: {err}")
        if time.time() - t0 > timeout:
            p.kill()
            raise AssertionError("no periodic checkpoint appeared")
        time.sleep(0.01)
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    assert p.returncode == -signal.SIGKILL
    return load_checkpoint(resume_file)["step"]


def _finish(args):
    p = _run(args)
    _, err = p.communicate(timeout=600)
    assert p.returncode == 0, err.decode()[-3000:]


def _same_weights(a, b):
    A, B = load_checkpoint(a), load_checkpoint(b)
    assert A["step"] == B["step"]
    assert A["model"].keys() == B["model"].keys()
    different = [k for k in A["model"] if not torch.equal(A["model"][k], B["model"][k])]
    assert not different, f"tensors differ after resuming: {different[:5]}"
    assert A["scale"] == B["scale"]


def _same_log(a, b, rows):
    """Loss logs equal row for row, bar the last column (wall-clock seconds)."""
    la, lb = a.read_text().splitlines(), b.read_text().splitlines()
    assert len(la) == len(lb) == rows + 1
    assert [line.rsplit(",", 1)[0] for line in la] == [line.rsplit(",", 1)[0] for line in lb]


def test_resume_after_kill_equals_uninterrupted(tmp_path, toy_data):
    store, cloud = toy_data
    ref, cut = tmp_path / "ref", tmp_path / "cut"
    ref.mkdir(), cut.mkdir()
    _finish(["12", store, cloud, ref, "0"])  # both stages, uninterrupted
    # stage 1 killed after a periodic checkpoint (step 8 or 16 of 24), then resumed
    assert _kill_after_checkpoint(["1", store, cloud, cut, "1"], cut / "s1.resume.pt") in (8, 16)
    assert not (cut / "s1.pt").exists()
    # resumed stage 1 runs to the end; stage 2 is killed in turn, then resumed
    assert _kill_after_checkpoint(["12", store, cloud, cut, "2"], cut / "s2.resume.pt") in (8, 16)
    assert (cut / "s1.pt").exists() and not (cut / "s1.resume.pt").exists()  # removed once finished
    _finish(["2", store, cloud, cut, "0"])
    assert not (cut / "s2.resume.pt").exists()
    for name in ("s1", "s2"):
        _same_weights(ref / f"{name}.pt", cut / f"{name}.pt")
        _same_log(ref / f"{name}.csv", cut / f"{name}.csv", 24)
