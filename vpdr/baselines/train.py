"""Training of the baselines: VPNet on absolute poses, BerHu-Net on depth."""

from __future__ import annotations

import dataclasses
import logging
import time
import types
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from vpdr.baselines.vpnet import ANGLES, VPNet, vpnet_loss
from vpdr.data.pairs import DataConfig, PairBatches
from vpdr.geometry import level_camera
from vpdr.io import open_store
from vpdr.io import sequence as seqio
from vpdr.log import progress
from vpdr.losses import berhu_loss
from vpdr.models import ModelConfig, VpDRNet
from vpdr.train.checkpoint import save_checkpoint
from vpdr.train.loop import (
    LossLog,
    colour_jitter,
    make_optimizer,
    make_scheduler,
    step_generator,
    train_mode,
    trunk_param_groups,
)
from vpdr.train.stage1 import input_views

log = logging.getLogger(__name__)


@dataclass
class BaselineConfig:
    """Training options of the baselines (config.yaml ``baselines:``)."""

    steps: int = 1500  # optimizer steps of each baseline
    batch_size: int = 16  # images per step
    optimizer: str = "sgd"  # "sgd" (the paper) or "adam"
    lr: float = 0.01  # VPNet's initial learning rate (the paper: 1e-2)
    berhu_lr: float = 0.001  # BerHu-Net's initial learning rate (the paper: 1e-3)
    momentum: float = 0.9  # SGD momentum
    weight_decay: float = 0.0005  # L2 weight decay
    plateau_window: int = 100  # steps per averaged loss for the plateau test
    plateau_patience: int = 3  # windows without improvement before the learning rate drops tenfold
    min_lr: float = 1.0e-5  # lower bound of the learning rate
    n_bins: int = 24  # VPNet: bins per Euler angle (the paper: 24)
    vpnet_head: str = "phi_vp"  # VPNet: "phi_vp" (VpDR-Net's hypercolumn and Phi_vp blocks -> linear:
    #   the layers VpDR-Net trains on a frozen trunk) or "linear" (res4 pooled -> linear, the paper's
    #   fine-tuned ResNet-50 with its classifier replaced; vpdr.baselines.vpnet.HEADS)
    vpnet_angles: str = "viewpoint"  # VPNet's Euler angles: "viewpoint" (Tulsiani & Malik's azimuth,
    #   elevation, in-plane about the training cameras' mean up) or "camera" (of R, z-y-x; earlier
    #   checkpoints); vpdr.baselines.vpnet
    w_T: float = 1.0  # VPNet: weight of the translation regression
    dropout: float = 0.3  # BerHu-Net: dropout before the depth convs (MC-dropout confidence)
    colour_jitter: float = 0.1  # brightness/contrast jitter amplitude
    trunk_lr_scale: float = 1.0  # the trunk's learning rate = this times the baseline's (0 = frozen),
    #   as train.trunk_lr_scale (the baselines train their trunk the way VpDR-Net does)
    freeze_trunk_bn: bool = False  # as train.freeze_trunk_bn
    log_every: int = 10  # steps between loss CSV rows


def supervised_poses(store, ground_truth) -> tuple[np.ndarray, np.ndarray]:
    """Ground-truth absolute poses (canonical frame, metres) of a store's frames."""
    s = open_store(store)
    gt = seqio.read_cameras(Path(ground_truth) / seqio.CAMERAS)
    ids = s.poses()["frame_ids"]
    return gt["R"][ids], gt["T"][ids]


def aligned_poses(store, sim3: dict) -> tuple[np.ndarray, np.ndarray]:
    """A store's poses moved into the reference frame by its alignment ``x_ref = s R x + t``."""
    P = open_store(store).poses()
    R = P["R"] @ sim3["R"].T
    return R, sim3["s"] * P["T"] - (R @ np.asarray(sim3["t"])[:, None])[..., 0]


class FrameBatches(torch.utils.data.Dataset):
    """Map-style: item ``step`` is a batch of single frames with absolute poses (seeded by step).

    Frames are read through :class:`vpdr.data.PairBatches`' bounded cache of resized frames
    (``cache_mb``): reading every frame from its Zarr store at each step made the baselines the
    slowest jobs of the toy DAG (VPNet 0.55-0.85 s per step, mostly store reads).
    """

    def __init__(self, stores, poses, height, width, batch_size, seed, n_steps, cache_mb: float = 256.0,
                 views: DataConfig | None = None, clouds=None):
        """``views``: the training views' options (object crops, background replacement; its size and
        cache are these arguments'), with ``clouds`` the sequences' fused clouds when they need them."""
        self.stores = [str(s) for s in stores]
        self.poses = poses
        self.h, self.w, self.bs, self.seed, self.n = height, width, batch_size, seed, n_steps
        cfg = DataConfig(height=height, width=width, cache_mb=cache_mb) if views is None else \
            dataclasses.replace(views, height=height, width=width, cache_mb=cache_mb)
        self._frames = PairBatches(self.stores, cfg, seed, n_steps, clouds=clouds if cfg.needs_clouds else None)
        self.lengths = self._frames.n_frames

    def __len__(self):
        return self.n

    def __getitem__(self, step):
        rng = np.random.default_rng([self.seed, int(step)])
        items = []
        for b in range(self.bs):
            i = int(rng.integers(len(self.stores)))
            f = int(rng.integers(self.lengths[i]))
            x = {k: v for k, v in self._frames.frame_input(i, f, self._frames.draw_rng(step, b, 0)).items()
                 if k not in ("R", "T")}
            if self.poses is not None:
                x["R"] = torch.from_numpy(self.poses[i][0][f]).float()
                x["T"] = torch.from_numpy(self.poses[i][1][f]).float()
            items.append(x)
        return {k: torch.stack([it[k] for it in items]) for k in items[0]}


def _train(model, params, data, loss_fn, cfg: BaselineConfig, lr, seed, out_path, log_csv, extra, desc):
    # optimizer/scheduler settings under TrainConfig's names
    opt_cfg = types.SimpleNamespace(optimizer=cfg.optimizer, lr=lr, momentum=cfg.momentum,
                                    weight_decay=cfg.weight_decay, plateau_patience=cfg.plateau_patience,
                                    min_lr=cfg.min_lr)
    opt, losses = make_optimizer(params, opt_cfg), LossLog(log_csv)
    sched = make_scheduler(opt, opt_cfg)
    window, t0 = [], time.perf_counter()
    train_mode(model, cfg.freeze_trunk_bn)
    loader = torch.utils.data.DataLoader(data, batch_size=None, sampler=range(cfg.steps))
    for step, batch in zip(progress(range(cfg.steps), desc=desc), loader, strict=False):
        batch["image"] = colour_jitter(batch["image"], cfg.colour_jitter, step_generator(seed, step, 2))
        terms = loss_fn(batch)
        loss = sum(terms.values())
        if not torch.isfinite(loss):
            raise FloatingPointError(f"{desc}: non-finite loss at step {step}; lower the learning rate")
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        window.append(float(loss.detach()))
        if len(window) == cfg.plateau_window:
            sched.step(float(np.mean(window)))
            window = []
        if step % cfg.log_every == 0:
            losses.write({"step": step, "lr": opt.param_groups[0]["lr"], "loss": float(loss.detach()),
                          **{k: float(v.detach()) for k, v in terms.items()}, "seconds": time.perf_counter() - t0})
    save_checkpoint(out_path, model, model.config, cfg.steps, extra)
    log.info("%s: %d steps in %.0f s", desc, cfg.steps, time.perf_counter() - t0)
    return Path(out_path)


def _views(views: DataConfig | None) -> dict:
    return input_views(views or DataConfig())


def train_vpnet(stores, poses, out_path, model_cfg: ModelConfig, cfg: BaselineConfig, seed: int = 0,
                log_csv=None, views: DataConfig | None = None, clouds=None) -> Path:
    """VPNet on absolute poses (aligned or ground truth), one (R, T) array pair per store.

    ``views``, ``clouds``: the training views (as VpDR-Net's, :func:`vpdr.train.stage1.data_config`)
    and the fused clouds they need (see :class:`FrameBatches`); None = whole frames.
    """
    if cfg.vpnet_angles not in ANGLES:
        raise ValueError(f"baselines.vpnet_angles: expected one of {ANGLES}, got {cfg.vpnet_angles!r}")
    frame = None
    if cfg.vpnet_angles == "viewpoint":
        try:
            frame = level_camera(np.concatenate([R for R, _ in poses]))
        except ValueError as e:
            # e.g. VPNet + aligned on a toy category whose two videos the alignment turned upside down
            # relative to each other: the baseline falls back to the camera angles (recorded in the
            # checkpoint's vpnet_frame: None) rather than failing the DAG for every other table.
            log.warning("%s; VPNet trains with the camera Euler angles instead (baselines.vpnet_angles: "
                        "camera)", e)
    torch.manual_seed(seed)
    net = VPNet(model_cfg, n_bins=cfg.n_bins, head=cfg.vpnet_head, frame=frame)
    data = FrameBatches(stores, poses, model_cfg.height, model_cfg.width, cfg.batch_size, seed, cfg.steps,
                        views=views, clouds=clouds)
    return _train(net, trunk_param_groups(net, (), cfg.trunk_lr_scale), data,
                  lambda b: vpnet_loss(net(b["image"]), b["R"], b["T"], weight_T=cfg.w_T, frame=frame), cfg,
                  cfg.lr, seed, out_path, log_csv,
                  {"n_bins": cfg.n_bins, "vpnet_head": cfg.vpnet_head, "stage": "vpnet", "input": _views(views),
                   "vpnet_frame": None if frame is None else frame.tolist()}, "VPNet")


def train_berhu(stores, out_path, model_cfg: ModelConfig, cfg: BaselineConfig, seed: int = 0,
                log_csv=None, views: DataConfig | None = None, clouds=None) -> Path:
    """BerHu-Net: Phi_depth alone (the VpDR-Net trunk and depth head) with the BerHu loss and dropout.

    Only metric (RGBD) stores make sense: without the viewpoint branch there is no estimate of the
    SfM scale, which is why the paper evaluates depth on LDOS only.
    """
    torch.manual_seed(seed)
    net = VpDRNet(dataclasses.replace(model_cfg, depth_dropout=cfg.dropout, pcl_branch=False))
    params = trunk_param_groups(net, ("vp.",), cfg.trunk_lr_scale)

    def loss_fn(b):
        d = net(b["image"])["depth"]
        return {"loss_berhu": berhu_loss(d, b["depth"], b["conf"])["loss_D"]}

    data = FrameBatches(stores, None, model_cfg.height, model_cfg.width, cfg.batch_size, seed, cfg.steps,
                        views=views, clouds=clouds)
    return _train(net, params, data, loss_fn, cfg, cfg.berhu_lr, seed, out_path, log_csv,
                  {"stage": "berhu", "input": _views(views)}, "BerHu-Net")
