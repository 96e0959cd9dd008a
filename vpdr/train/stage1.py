"""Stage 1: Phi_vp and Phi_depth trained jointly on Siamese pairs (paper secs. 3.2-3.3, 4)."""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
import torch

from vpdr.augment import AugmentConfig, augment_batch
from vpdr.data import DataConfig, PairBatches
from vpdr.log import progress
from vpdr.losses import ScaleTracker, depth_nll, viewpoint_loss
from vpdr.models import ModelConfig, VpDRNet
from vpdr.train.checkpoint import save_checkpoint
from vpdr.train.config import TrainConfig
from vpdr.train.loop import (
    LossLog,
    Resumable,
    colour_jitter,
    make_optimizer,
    make_scheduler,
    run_signature,
    step_generator,
)

log = logging.getLogger(__name__)


def _split(x: torch.Tensor, B: int):
    """(2B, ...) network outputs -> (B, ...) for frames t and t'."""
    x = x.view(B, 2, *x.shape[1:])
    return x[:, 0], x[:, 1]


def stage1_step(model: VpDRNet, batch: dict, names: list[str], scale: ScaleTracker, cfg: TrainConfig,
                aug_cfg: AugmentConfig, seed: int, step: int) -> tuple[torch.Tensor, dict]:
    """Loss of one batch of pairs (augmentation included); updates the scale tracker."""
    B = batch["image"].shape[0]
    metric = batch["metric"]
    depth_mask = None
    if aug_cfg.enabled and step >= cfg.augment_warmup:
        warp_depth = None
        if aug_cfg.depth_source == "network" and model.depth is not None:
            # the network's own depth (almost no holes), in the sequence's units: d = d_hat / lambda
            was = model.training
            model.eval()
            with torch.no_grad():
                d_hat = model(batch["image"].flatten(0, 1))["depth"].view(B, 2, *batch["depth"].shape[2:])
            model.train(was)
            lam = scale.get(names, metric).view(B, 1, 1, 1)
            warp_depth = d_hat / lam
        aug = augment_batch(batch, aug_cfg, step_generator(seed, step, 1), depth=warp_depth)
        depth_mask = ~aug["hole"]
        if warp_depth is not None:
            # a view warped with the predicted depth carries no depth measurement to learn from
            depth_mask &= ~aug["augmented"][..., None, None]
        batch = {**batch, **{k: aug[k] for k in ("image", "R", "T")}}
        if warp_depth is None:
            batch["depth"], batch["conf"] = aug["depth"], aug["conf"]
    x = colour_jitter(batch["image"].flatten(0, 1), cfg.colour_jitter, step_generator(seed, step, 2))
    out = model(x)
    pt = {k: _split(out[k], B)[0] for k in ("R", "T", "sigma_R", "sigma_T")}
    pu = {k: _split(out[k], B)[1] for k in ("R", "T", "sigma_R", "sigma_T")}
    R, T = batch["R"], batch["T"]
    vp = viewpoint_loss(pt, pu, R[:, 0], T[:, 0], R[:, 1], T[:, 1], metric, prob=cfg.prob)
    scale.update(names, vp["lambda"], metric)
    loss = cfg.w_R * vp["loss_R"] + cfg.w_T * vp["loss_T"]
    stats = {"loss_R": float(vp["loss_R"]), "loss_T": float(vp["loss_T"]),
             "e_R_rel_deg_med": float(vp["e_R_rel_deg"].median())}
    if model.depth is not None:
        lam = scale.get(names, metric).repeat_interleave(2)
        dl = depth_nll(out["depth"], out["sigma_depth"], batch["depth"].flatten(0, 1),
                       batch["conf"].flatten(0, 1), scale=lam,
                       mask=None if depth_mask is None else depth_mask.flatten(0, 1))
        loss = loss + cfg.w_depth * dl["loss_D"]
        stats.update(loss_D=float(dl["loss_D"]), depth_abs_rel=float(dl["abs_rel"].nanmean()))
    return loss, stats


def train_stage1(stores, out_path, model_cfg: ModelConfig, cfg: TrainConfig, aug_cfg: AugmentConfig | None = None,
                 seed: int = 0, log_csv=None, ckpt_path=None, stop_after: int | None = None) -> Path:
    """Train Phi_vp (+ Phi_depth) and write the final checkpoint to ``out_path``.

    Args:
        stores: Zarr stores that passed the quality gate (one per sequence).
        out_path: final checkpoint (``torch.load(weights_only=True)``-loadable).
        model_cfg, cfg, aug_cfg: network, training and augmentation options.
        seed: all randomness (initial weights, pairs, augmentation, jitter) derives from it.
        log_csv: loss CSV path. ckpt_path: periodic checkpoint to resume from (default
            ``<out_path>.resume.pt``). stop_after: stop (without the final checkpoint) after this
            many steps of this call -- for tests of resuming.

    Returns:
        ``out_path``.
    """
    out_path = Path(out_path)
    aug_cfg = aug_cfg or AugmentConfig()
    stores = [Path(s) for s in stores]
    names = [f"{s.parent.name}/{s.stem}" for s in stores]
    resumable = Resumable(ckpt_path or out_path.with_suffix(".resume.pt"),
                          run_signature(stores=stores, model=model_cfg, train=cfg, augment=aug_cfg, seed=seed,
                                        stage=1))
    torch.manual_seed(seed)
    model = VpDRNet(model_cfg)
    params = [p for n, p in model.named_parameters() if not n.startswith("pcl.")]
    opt = make_optimizer(params, cfg)
    sched = make_scheduler(opt, cfg)
    scale = ScaleTracker(cfg.scale_momentum)
    start, window = 0, []
    ck = resumable.load()
    if ck is not None:
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        sched.load_state_dict(ck["scheduler"])
        scale.load_state_dict(ck["scale"])
        start, window = int(ck["step"]), list(ck["window"])
    data = PairBatches(stores, DataConfig(model_cfg.height, model_cfg.width, cfg.batch_size, cfg.max_frame_gap,
                                          cfg.num_workers), seed=seed, n_steps=cfg.steps)
    loader = torch.utils.data.DataLoader(data, batch_size=None, sampler=range(start, cfg.steps),
                                         num_workers=cfg.num_workers)
    losses = LossLog(log_csv, resume_step=start)
    model.train()
    t0 = time.perf_counter()
    last = start
    for step, batch in zip(progress(range(start, cfg.steps), desc="stage 1", initial=start, total=cfg.steps),
                           loader, strict=False):
        if stop_after is not None and step - start >= stop_after:
            break
        seq_names = [names[i] for i in batch["seq"].tolist()]
        loss, stats = stage1_step(model, batch, seq_names, scale, cfg, aug_cfg, seed, step)
        if not torch.isfinite(loss):
            raise FloatingPointError(f"stage 1: non-finite loss at step {step} ({stats}); lower train.lr")
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(params, cfg.grad_clip)
        opt.step()
        window.append(float(loss))
        if len(window) == cfg.plateau_window:
            sched.step(float(np.mean(window)))
            window = []
        if step % cfg.log_every == 0 or step == cfg.steps - 1:
            losses.write({"step": step, "lr": opt.param_groups[0]["lr"], "loss": float(loss), **stats,
                          "seconds": time.perf_counter() - t0})
        last = step + 1
        if last % cfg.checkpoint_every == 0 and last < cfg.steps:
            resumable.save(model, model_cfg, last, optimizer=opt.state_dict(), scheduler=sched.state_dict(),
                           scale=scale.state_dict(), window=window)
    if last < cfg.steps:
        return out_path  # stopped early on purpose (stop_after): no final checkpoint
    save_checkpoint(out_path, model, model_cfg, last, {"scale": scale.state_dict(), "stage": 1,
                                                       "sequences": names})
    log.info("stage 1 done: %d steps in %.0f s", cfg.steps, time.perf_counter() - t0)
    return out_path
