"""Stage 2: Phi_pcl trained on the frozen stage-1 network (paper sec. 3.4 and 5)."""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
import open3d as o3d
import torch

from vpdr.data import DataConfig, PairBatches
from vpdr.data.pairs import frame_to_input
from vpdr.io import open_store
from vpdr.log import progress
from vpdr.losses import ScaleTracker, pointcloud_loss, sequence_to_global
from vpdr.train.checkpoint import load_model, save_checkpoint
from vpdr.train.config import TrainConfig
from vpdr.train.loop import LossLog, Resumable, make_optimizer, make_scheduler, run_signature, step_generator

log = logging.getLogger(__name__)


def read_cloud(path) -> np.ndarray:
    pts = np.asarray(o3d.io.read_point_cloud(str(path)).points)
    if len(pts) == 0:
        raise ValueError(f"{path}: empty or unreadable point cloud")
    return pts


def _sample(pts: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    return pts[rng.choice(len(pts), n, replace=len(pts) < n)]


@torch.no_grad()
def average_category_cloud(model, stores, clouds, scale: ScaleTracker, names, M: int, seed: int,
                           frames_per_sequence: int = 4) -> torch.Tensor:
    """An average category cloud in the network's global frame, (M, 3): each sequence's GT cloud
    moved to the global frame through a few of its frames' predicted poses, then M random points of
    the union (the paper: "randomly sampling points from the ground truth models")."""
    rng = np.random.default_rng(seed)
    c = model.config
    parts = []
    for store, cloud, name in zip(stores, clouds, names, strict=True):
        s = open_store(store)
        for f in rng.choice(len(s), min(frames_per_sequence, len(s)), replace=False):
            fr = s.frame(int(f))
            x = frame_to_input(fr["image"], fr["K"], c.height, c.width)
            out = model(x["image"][None])
            lam = scale.get([name], s.metric_scale)
            P = torch.from_numpy(_sample(cloud, 2 * M // max(len(stores), 1) + 1, rng)).float()[None]
            parts.append(sequence_to_global(P, torch.from_numpy(fr["R"]).float()[None],
                                            torch.from_numpy(fr["T"]).float()[None], out["R"], out["T"], lam)[0])
    allp = torch.cat(parts)
    return allp[torch.from_numpy(rng.choice(len(allp), M, replace=len(allp) < M))]


def train_stage2(stores, clouds, stage1_path, out_path, cfg: TrainConfig, seed: int = 0, log_csv=None,
                 ckpt_path=None, stop_after: int | None = None) -> Path:
    """Train Phi_pcl on the frozen stage-1 network and write the full model to ``out_path``.

    Args:
        stores: the training stores; clouds: their fused GT point clouds (PLY, sequence frame/units).
        stage1_path: stage-1 checkpoint. Other arguments as :func:`vpdr.train.train_stage1`.
    """
    out_path = Path(out_path)
    stores, clouds = [Path(s) for s in stores], [Path(c) for c in clouds]
    if len(stores) != len(clouds):
        raise ValueError(f"train_stage2: {len(stores)} stores but {len(clouds)} clouds")
    model, ck1 = load_model(stage1_path)
    model_cfg = model.config
    if model.pcl is None:
        raise ValueError(f"{stage1_path}: this network has no Phi_pcl (depth_branch or pcl_branch is off)")
    names = [f"{s.parent.name}/{s.stem}" for s in stores]
    scale = ScaleTracker()
    scale.load_state_dict(ck1["scale"])
    gt = [read_cloud(c) for c in clouds]
    resumable = Resumable(ckpt_path or out_path.with_suffix(".resume.pt"),
                          run_signature(stores=stores, clouds=clouds, stage1=str(stage1_path), train=cfg,
                                        seed=seed, stage=2))
    torch.manual_seed(seed)
    opt = make_optimizer(model.pcl.parameters(), cfg)
    sched = make_scheduler(opt, cfg)
    start, window = 0, []
    ck = resumable.load()
    if ck is not None:
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        sched.load_state_dict(ck["scheduler"])
        start, window = int(ck["step"]), list(ck["window"])
    else:
        model.init_support_bias(average_category_cloud(model, stores, gt, scale, names, model_cfg.n_support, seed))
    data = PairBatches(stores, DataConfig(model_cfg.height, model_cfg.width, cfg.batch_size, cfg.max_frame_gap,
                                          cfg.num_workers), seed=seed + 1, n_steps=cfg.steps_stage2)
    loader = torch.utils.data.DataLoader(data, batch_size=None, sampler=range(start, cfg.steps_stage2),
                                         num_workers=cfg.num_workers)
    losses = LossLog(log_csv, resume_step=start)
    model.eval()  # trunk, Phi_vp, Phi_depth frozen (batch-norm statistics too)
    model.pcl.train()
    t0, last = time.perf_counter(), start
    for step, batch in zip(progress(range(start, cfg.steps_stage2), desc="stage 2", initial=start,
                                    total=cfg.steps_stage2), loader, strict=False):
        if stop_after is not None and step - start >= stop_after:
            break
        g = step_generator(seed, step, 3)
        x, K = batch["image"].flatten(0, 1), batch["K"].flatten(0, 1)
        with torch.no_grad():
            base = model(x)
        n = int(torch.randint(model_cfg.pcl_points_train[0], model_cfg.pcl_points_train[1] + 1, (1,),
                              generator=g))
        out = model.complete_pointcloud(base, K, n_points=n, generator=g)
        seq = batch["seq"].repeat_interleave(2).tolist()
        rng = np.random.default_rng([seed, step])
        P = torch.from_numpy(np.stack([_sample(gt[i], cfg.gt_points, rng) for i in seq])).float()
        lam = scale.get([names[i] for i in seq], batch["metric"].repeat_interleave(2))
        C = sequence_to_global(P, batch["R"].flatten(0, 1), batch["T"].flatten(0, 1), base["R"], base["T"], lam)
        pl = pointcloud_loss(out, C, loss=cfg.pcl_loss)
        loss = cfg.w_pcl * pl["loss_pcl"] + (cfg.w_delta * pl["loss_delta"] if "loss_delta" in pl else 0.0)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(model.pcl.parameters(), cfg.grad_clip)
        opt.step()
        window.append(float(loss))
        if len(window) == cfg.plateau_window:
            sched.step(float(np.mean(window)))
            window = []
        if step % cfg.log_every == 0 or step == cfg.steps_stage2 - 1:
            losses.write({"step": step, "lr": opt.param_groups[0]["lr"], "loss": float(loss),
                          "loss_pcl": float(pl["loss_pcl"]), "loss_delta": float(pl.get("loss_delta", 0.0)),
                          "seconds": time.perf_counter() - t0})
        last = step + 1
        if last % cfg.checkpoint_every == 0 and last < cfg.steps_stage2:
            resumable.save(model, model_cfg, last, optimizer=opt.state_dict(), scheduler=sched.state_dict(),
                           window=window)
    if last < cfg.steps_stage2:
        return out_path
    save_checkpoint(out_path, model, model_cfg, last, {"scale": scale.state_dict(), "stage": 2,
                                                       "sequences": names})
    log.info("stage 2 done: %d steps in %.0f s", cfg.steps_stage2, time.perf_counter() - t0)
    return out_path
