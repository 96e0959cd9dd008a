"""Stage 2: Phi_pcl trained on the frozen stage-1 network (paper sec. 3.4 and 5).

Per step, for each of the 2B images of a batch: the frozen network's depth, pose and HC (eval mode,
no gradients); the leave-out input cloud (n points, n uniform in ``model.pcl_points_train``, drawn by
depth confidence); the image's GT cloud (``train.gt_points`` random points of its sequence's fused
cloud) moved into the network's global frame through the frame's sequence pose, the scale lambda
and the predicted pose (:func:`vpdr.losses.sequence_to_global`); then l_pcl + w_delta l_delta (or the
Chamfer ablation). Before the first step the support-point bias of Phi_pcl's last layer is set to an
average category cloud (:func:`average_category_cloud`, the paper's initialization).
"""

from __future__ import annotations

import hashlib
import logging
import time
from pathlib import Path

import numpy as np
import open3d as o3d
import torch

from vpdr.data import PairBatches
from vpdr.data.pairs import frame_to_input
from vpdr.io import open_store
from vpdr.losses import ScaleTracker, pointcloud_loss, sequence_to_global
from vpdr.train.checkpoint import load_model, save_checkpoint
from vpdr.train.config import TrainConfig
from vpdr.train.loop import Resumable, fit, run_signature, step_generator
from vpdr.train.stage1 import data_config, sequence_name

log = logging.getLogger(__name__)


def read_cloud(path) -> np.ndarray:
    """(N, 3) float64 points of a PLY file; ValueError naming the file if it is empty or unreadable."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: point cloud not found")
    pts = np.asarray(o3d.io.read_point_cloud(str(path)).points)
    if len(pts) == 0:
        raise ValueError(f"{path}: empty or unreadable point cloud")
    return pts


def _sample(pts: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    return pts[rng.choice(len(pts), n, replace=len(pts) < n)]


def file_digest(path) -> str:
    """SHA-256 of a file (so a resumed stage 2 never continues on another stage-1 network)."""
    h = hashlib.sha256()
    with Path(path).open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:16]


@torch.no_grad()
def average_category_cloud(model, stores, clouds, scale: ScaleTracker, names, M: int, seed: int,
                           frames_per_sequence: int = 4, data: PairBatches | None = None) -> torch.Tensor:
    """An average category cloud in the network's global frame, (M, 3) network units.

    Each sequence's GT cloud is moved to the global frame through a few of its frames' predicted
    poses (each frame's view of where the object is), then M random points of the union are kept
    (the paper: "randomly sampling points from the ground truth models").

    Args:
        model: the stage-1 network (eval mode). stores, clouds: training stores and their GT clouds
            ((N_i, 3) arrays in sequence units). scale: the stage-1 scale tracker; names: its keys.
        data: the training loader over ``stores``: frames are then shown as trained on (its object
            crops, centred); None = whole frames resized.
    """
    rng = np.random.default_rng(seed)
    c = model.config
    parts = []
    for i, (store, cloud, name) in enumerate(zip(stores, clouds, names, strict=True)):
        s = open_store(store)
        P = s.poses()
        images = s["images"]
        for f in np.sort(rng.choice(len(s), min(frames_per_sequence, len(s)), replace=False)):
            x = frame_to_input(images[int(f)], P["K"][f], c.height, c.width) if data is None or not \
                data.cfg.object_crop else data.frame_input(i, int(f))
            out = model(x["image"][None])
            lam = scale.get([name], s.metric_scale)
            pts = torch.from_numpy(_sample(cloud, 2 * M // max(len(stores), 1) + 1, rng)).float()[None]
            R, T = torch.from_numpy(P["R"][f]).float()[None], torch.from_numpy(P["T"][f]).float()[None]
            parts.append(sequence_to_global(pts, R, T, out["R"], out["T"], lam)[0])
    allp = torch.cat(parts)
    return allp[torch.from_numpy(rng.choice(len(allp), M, replace=len(allp) < M))]


def stage2_step(model, batch: dict, gt: list[np.ndarray], names: list[str], scale: ScaleTracker,
                cfg: TrainConfig, seed: int, step: int) -> tuple[torch.Tensor, dict]:
    """Loss of one stage-2 batch (all 2B images of the pairs); the trunk and heads stay frozen."""
    g = step_generator(seed, step, 3)
    c = model.config
    x, K = batch["image"].flatten(0, 1), batch["K"].flatten(0, 1)
    with torch.no_grad():
        base = model(x)
    n = int(torch.randint(c.pcl_points_train[0], c.pcl_points_train[1] + 1, (1,), generator=g))
    out = model.complete_pointcloud(base, K, n_points=n, generator=g)
    seq = batch["seq"].repeat_interleave(2).tolist()
    rng = np.random.default_rng([seed, step, 4])
    P = torch.from_numpy(np.stack([_sample(gt[i], cfg.gt_points, rng) for i in seq])).float()
    lam = scale.get([names[i] for i in seq], batch["metric"].repeat_interleave(2))
    C = sequence_to_global(P, batch["R"].flatten(0, 1), batch["T"].flatten(0, 1), base["R"], base["T"], lam)
    pl = pointcloud_loss(out, C, loss=cfg.pcl_loss)
    loss = cfg.w_pcl * pl["loss_pcl"]
    if cfg.pcl_loss == "nn":
        loss = loss + cfg.w_delta * pl["loss_delta"]
    return loss, {"loss_pcl": pl["loss_pcl"].item(), "l_pcl": pl["l_pcl"].mean().item(),
                  "loss_delta": pl["loss_delta"].item(), "n_points": n}


def train_stage2(stores, clouds, stage1_path, out_path, cfg: TrainConfig, seed: int = 0, log_csv=None,
                 ckpt_path=None, stop_after: int | None = None) -> Path:
    """Train Phi_pcl on the frozen stage-1 network and write the full model to ``out_path``.

    Args:
        stores: the training stores; clouds: their fused GT point clouds (PLY, sequence frame/units),
            in the same order.
        stage1_path: stage-1 checkpoint. Other arguments as :func:`vpdr.train.train_stage1`.

    Returns:
        ``out_path`` (a checkpoint with every stage-1 entry plus ``stage: 2``).
    """
    out_path = Path(out_path)
    stores, clouds = [Path(s) for s in stores], [Path(c) for c in clouds]
    if len(stores) != len(clouds):
        raise ValueError(f"train_stage2: {len(stores)} stores but {len(clouds)} clouds")
    model, ck1 = load_model(stage1_path)
    model_cfg = model.config
    if model.pcl is None:
        raise ValueError(f"{stage1_path}: this network has no Phi_pcl (depth_branch or pcl_branch is off)")
    names = [sequence_name(s) for s in stores]
    scale = ScaleTracker()
    scale.load_state_dict(ck1["scale"])
    missing = [n for n, s in zip(names, stores, strict=True)
               if not open_store(s).metric_scale and scale.count(n) == 0]
    if missing:
        raise ValueError(f"train_stage2: {stage1_path} has no scale for the SfM sequence(s) {missing} "
                         "(stage 2 must train on stage 1's sequences)")
    views = ck1.get("input", {"object_crop": False})
    if bool(views["object_crop"]) != bool(cfg.object_crop):
        raise ValueError(f"train_stage2: train.object_crop is {cfg.object_crop} but {stage1_path} was trained "
                         f"with object_crop {views['object_crop']} (stage 2 must see stage 1's views)")
    gt = [read_cloud(c) for c in clouds]
    resumable = Resumable(ckpt_path or out_path.with_suffix(".resume.pt"),
                          run_signature(stores=stores, clouds=clouds, stage1=file_digest(stage1_path),
                                        train=cfg, seed=seed, stage=2))
    torch.manual_seed(seed)
    # stage 1's curriculum of sequences is stage 1's: Phi_pcl trains on every sequence from the start
    data = PairBatches(stores, data_config(model_cfg, cfg, curriculum=False), seed=seed + 1,
                       n_steps=cfg.steps_stage2, clouds=clouds)

    def fresh():
        M = model_cfg.n_support
        model.init_support_bias(average_category_cloud(model, stores, gt, scale, names, M, seed, data=data))

    def train_mode():
        model.eval()  # trunk, Phi_vp, Phi_depth frozen (batch-norm statistics too)
        model.pcl.train()

    def step_fn(step, batch):
        return stage2_step(model, batch, gt, names, scale, cfg, seed, step)

    t0 = time.perf_counter()
    last = fit(desc="stage 2", model=model, params=list(model.pcl.parameters()), data=data,
               n_steps=cfg.steps_stage2, step_fn=step_fn, cfg=cfg.for_stage2(), resumable=resumable,
               log_csv=log_csv, on_fresh_start=fresh, set_mode=train_mode, stop_after=stop_after)
    if last < cfg.steps_stage2:
        return out_path
    model.eval()
    extra = {k: v for k, v in ck1.items() if k not in ("format", "model", "model_config", "step")}
    save_checkpoint(out_path, model, model_cfg, last, {**extra, "stage": 2, "stage1_step": int(ck1["step"]),
                                                       "seconds_stage2": time.perf_counter() - t0})
    resumable.remove()
    log.info("stage 2 done: %d steps in %.0f s", cfg.steps_stage2, time.perf_counter() - t0)
    return out_path
