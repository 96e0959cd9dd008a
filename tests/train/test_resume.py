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

import pytest
import torch

from vpdr.train import load_checkpoint

SCRIPT = textwrap.dedent("""
    import sys, torch
    from vpdr.augment import AugmentConfig
    from vpdr.models import ModelConfig
    from vpdr.train import TrainConfig, train_stage1, train_stage2
    torch.set_num_threads(1)
    stage, store, cloud, out, delay = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], float(sys.argv[5])
    # a small network and few steps; augmentation on from step 4 and a plateau window so that every
    # piece of state (augmentation draws, scale tracker, scheduler) takes part
    model = ModelConfig(height=30, width=40, base_width=8, hc_channels=16, vp_channels=(16, 16, 16),
                        depth_channels=(8, 8), pcl_width=32, n_support=64, pcl_points_train=(50, 200),
                        pcl_points_test=100)
    cfg = TrainConfig(steps=24, steps_stage2=24, batch_size=2, checkpoint_every=8, log_every=1,
                      augment_warmup=4, plateau_window=5, plateau_patience=0, decay_last=0.25, gt_points=128)
    slow = None
    if delay > 0:  # slow each step down so that the parent can kill the run between checkpoints
        import time, vpdr.train.stage1 as s1, vpdr.train.stage2 as s2
        mod = s1 if stage == "1" else s2
        name = "stage1_step" if stage == "1" else "stage2_step"
        fn = getattr(mod, name)
        def slow(*a, **k):
            time.sleep(delay)
            return fn(*a, **k)
        setattr(mod, name, slow)
    if stage == "1":
        train_stage1([store], out + "/s1.pt", model, cfg, AugmentConfig(), seed=5, log_csv=out + "/s1.csv")
    else:
        train_stage2([store], [cloud], sys.argv[6], out + "/s2.pt", cfg, seed=5, log_csv=out + "/s2.csv")
""")


def _run(args, **kw):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.Popen([sys.executable, "-c", SCRIPT, *map(str, args)], env=env, stderr=subprocess.PIPE,
                            **kw)


def _kill_after_checkpoint(args, resume_file, timeout=120):
    p = _run(args)
    t0 = time.time()
    while not resume_file.exists():
        if p.poll() is not None:
            err = p.stderr.read().decode()[-2000:]
            raise AssertionError(f"training ended before its first checkpoint: {err}")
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
    _, err = p.communicate(timeout=300)
    assert p.returncode == 0, err.decode()[-3000:]


def _same_weights(a, b):
    A, B = load_checkpoint(a), load_checkpoint(b)
    assert A["step"] == B["step"]
    assert A["model"].keys() == B["model"].keys()
    different = [k for k in A["model"] if not torch.equal(A["model"][k], B["model"][k])]
    assert not different, f"tensors differ after resuming: {different[:5]}"
    assert A["scale"] == B["scale"]


@pytest.mark.parametrize("stage", ["1", "2"])
def test_resume_after_kill_equals_uninterrupted(tmp_path, toy_data, stage):
    store, cloud = toy_data
    ref, cut = tmp_path / "ref", tmp_path / "cut"
    ref.mkdir(), cut.mkdir()
    extra = []
    if stage == "2":  # both stage-2 runs start from one stage-1 checkpoint
        _finish(["1", store, cloud, ref, 0])
        extra = [ref / "s1.pt"]
    out = f"s{stage}.pt"
    _finish([stage, store, cloud, ref, 0, *extra])
    killed_at = _kill_after_checkpoint([stage, store, cloud, cut, 0.15, *extra], cut / f"s{stage}.resume.pt")
    assert killed_at in (8, 16) and not (cut / out).exists()
    _finish([stage, store, cloud, cut, 0, *extra])
    assert not (cut / f"s{stage}.resume.pt").exists()  # removed once the final checkpoint is written
    _same_weights(ref / out, cut / out)
    # the loss log of the resumed run is the uninterrupted one's, row for row (bar the timings)
    ra, rb = (p.read_text().splitlines() for p in (ref / f"s{stage}.csv", cut / f"s{stage}.csv"))
    assert len(ra) == len(rb) == 25
    strip = [",".join(line.split(",")[:-1]) for line in ra], [",".join(line.split(",")[:-1]) for line in rb]
    assert strip[0] == strip[1]
