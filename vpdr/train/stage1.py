"""Stage 1: Phi_vp and Phi_depth trained jointly on Siamese pairs (paper secs. 3.2-3.4, 4 and 5).

One step (batch of B pairs, 2B images):

1. after ``train.augment_warmup`` steps, the geometry-aware augmentation (sec. 4) replaces some
   images by views warped from a perturbed camera, with the network's own depth (one extra forward
   pass without gradients, in eval mode so batch-norm statistics are not disturbed) converted to
   the sequence's units with the current scale lambda, or with the store's depth
   (``augment.depth_source``);
2. colour jitter, one forward pass of the 2B images;
3. the Siamese viewpoint losses L_R, L_T (or l_R, l_T with ``train.prob: false``) on each pair, the
   per-sequence scale lambda folded into a moving average, and the Laplace depth NLL on the pixels
   with a measured depth (views warped with the network's depth carry no depth label).

Cost at toy scale (measured, one thread, CPU seconds per step of 8 pairs at 60x80): forward and
backward ~0.15 s with ``depth_channels: [16, 8]`` (0.23 s with the default [32, 16]: the full-resolution
up-projection dominates), augmentation ~0.08 s (extra forward + warp), data ~0.05 s uncached and
~0.001 s cached. See benchmarks/bench_train.py.
"""

from __future__ import annotations

import logging
import shutil
import time
from pathlib import Path

import numpy as np
import torch

from vpdr.augment import AugmentConfig, augment_batch
from vpdr.data import DataConfig, PairBatches
from vpdr.geometry import scale_intrinsics
from vpdr.io import open_store
from vpdr.losses import ScaleTracker, depth_nll, viewpoint_loss
from vpdr.metrics.pose import relative_pose_errors
from vpdr.models import ModelConfig, VpDRNet
from vpdr.train.checkpoint import save_checkpoint
from vpdr.train.config import TrainConfig
from vpdr.train.loop import (
    Resumable,
    colour_jitter,
    fit,
    read_loss_csv,
    run_signature,
    step_generator,
    train_mode,
    trunk_param_groups,
)
from vpdr.train.monitor import predict_store_poses, winding

log = logging.getLogger(__name__)


def sequence_name(store) -> str:
    """``<category>/<sequence>`` from a store path ``.../<category>/<sequence>.zarr`` (scale-tracker key)."""
    store = Path(store)
    return f"{store.parent.name}/{store.stem}"


VIEW_FIELDS = ("object_crop", "crop_margin", "crop_scale_jitter", "crop_centre_jitter", "background_other",
               "background_texture", "background_flat", "mask_threshold", "dolly_probability", "dolly_range")
"""TrainConfig fields that are DataConfig's (how training frames become views), same names."""


def data_config(model_cfg: ModelConfig, cfg: TrainConfig, curriculum: bool = True) -> DataConfig:
    """The pair loader's options for a network and a training config; ``curriculum``: with stage 1's
    choice of pairs (the curriculum of sequences ``train.first_sequences``, ``train.far_pairs``), else
    every sequence from the first step and pairs drawn anywhere (stage 2)."""
    first = dict(first_sequences=cfg.first_sequences, first_sequences_steps=cfg.first_sequences_steps,
                 far_pairs=cfg.far_pairs, far_pair_deg=cfg.far_pair_deg) if curriculum else {}
    return DataConfig(model_cfg.height, model_cfg.width, cfg.batch_size, cfg.max_frame_gap, cfg.num_workers,
                      cfg.cache_mb, **first, **{k: getattr(cfg, k) for k in VIEW_FIELDS})


def input_views(data_cfg: DataConfig) -> dict:
    """What a checkpoint records of its training views (``ck["input"]``): the evaluation and
    ``vpdr predict`` cut test images the same way (``object_crop``, ``crop_margin``)."""
    return {"object_crop": bool(data_cfg.object_crop), "crop_margin": float(data_cfg.crop_margin)}


def _split(x: torch.Tensor, B: int):
    """(2B, ...) network outputs -> (B, ...) for frames t and t'."""
    x = x.view(B, 2, *x.shape[1:])
    return x[:, 0], x[:, 1]


def _picks_any(gen: torch.Generator, n: int, probability: float) -> bool:
    """Whether :func:`vpdr.augment.augment_batch` will augment any of n samples with this generator.

    Steps where it picks none skip augmentation altogether, the network-depth forward pass
    included. It decides with its first draw, ``rand(n) < probability``, which a copy of the
    generator replays without consuming the original's draws.
    """
    probe = torch.Generator()
    probe.set_state(gen.get_state())
    return bool((torch.rand(n, generator=probe) < probability).any())


def stage1_step(model: VpDRNet, batch: dict, names: list[str], scale: ScaleTracker, cfg: TrainConfig,
                aug_cfg: AugmentConfig, seed: int, step: int) -> tuple[torch.Tensor, dict]:
    """Loss of one batch of pairs (augmentation included); updates the scale tracker.

    Args:
        batch: a :class:`vpdr.data.PairBatches` item (leading (B, 2) pair dimensions).
        names: B sequence names (scale-tracker keys) of the pairs.

    Returns:
        (weighted total loss, dict of floats for the loss log).
    """
    B = batch["image"].shape[0]
    metric = batch["metric"]
    depth_mask = None
    gen = step_generator(seed, step, 1)
    if aug_cfg.enabled and step >= cfg.augment_warmup and _picks_any(gen, 2 * B, aug_cfg.probability):
        warp_depth = None
        if aug_cfg.depth_source == "network" and model.depth is not None:
            # the network's own depth (almost no holes), in the sequence's units: d = d_hat / lambda
            modes = [m.training for m in model.modules()]  # restored module by module (frozen BN stays)
            model.eval()
            with torch.no_grad():
                d_hat = model(batch["image"].flatten(0, 1))["depth"].view(B, 2, *batch["depth"].shape[2:])
            for m, mode in zip(model.modules(), modes, strict=True):
                m.training = mode
            lam = scale.get(names, metric).view(B, 1, 1, 1)
            warp_depth = d_hat / lam
        aug = augment_batch(batch, aug_cfg, gen, depth=warp_depth)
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
    stats = {"loss_R": vp["loss_R"].item(), "loss_T": vp["loss_T"].item(),
             "e_R_rel_deg_med": vp["e_R_rel_deg"].median().item()}
    if model.depth is not None:
        lam = scale.get(names, metric).repeat_interleave(2)
        dl = depth_nll(out["depth"], out["sigma_depth"], batch["depth"].flatten(0, 1),
                       batch["conf"].flatten(0, 1), scale=lam,
                       mask=None if depth_mask is None else depth_mask.flatten(0, 1))
        loss = loss + cfg.w_depth * dl["loss_D"]
        stats.update(loss_D=dl["loss_D"].item(), depth_abs_rel=dl["abs_rel"].nanmean().item())
    return loss, stats


def training_intrinsics(stores, height: int, width: int, data: PairBatches | None = None) -> list[list[float]]:
    """Median intrinsics of the training frames at the network's input size, (3, 3) as lists.

    Saved in the checkpoint: :func:`vpdr.predict.predict_images` assumes them for an image given
    without intrinsics (the network learned depth at the training cameras' field of view). With
    object crops (``data`` given, ``data.cfg.object_crop``) they are the median of the centred
    crops' K of up to 16 frames per sequence (a crop's focal follows the object's size).
    """
    if data is not None and data.cfg.object_crop:
        Ks = [data.frame_arrays(i, int(f))["K"] for i, n in enumerate(data.n_frames)
              for f in np.linspace(0, n - 1, min(n, 16)).round()]
        return np.median(np.stack(Ks), axis=0).tolist()
    Ks = []
    for s in stores:
        st = open_store(s)
        h, w = st["images"].shape[1:3]
        Ks.append(scale_intrinsics(st["K"][...], width / w, height / h))
    return np.median(np.concatenate(Ks), axis=0).tolist()


def restart_seeds(seed: int, n: int) -> list[int]:
    """The seeds of stage 1's ``n`` restarts: ``seed`` first (so one restart is the plain run), then
    seeds derived from it with NumPy's ``SeedSequence``."""
    return [seed] + [int(np.random.SeedSequence([seed, k]).generate_state(1)[0] % 2**31) for k in range(1, n)]


def restart_paths(out_path, log_csv, k: int) -> tuple[Path, Path]:
    """Restart ``k``'s resume checkpoint (next to ``out_path``; removed at the end) and loss CSV (next
    to ``log_csv``, else next to ``out_path``; kept as a log)."""
    out_path = Path(out_path)
    csv = Path(log_csv) if log_csv is not None else out_path.with_suffix(".csv")
    return out_path.with_suffix(f".restart{k}.pt"), csv.with_name(f"{csv.stem}.restart{k}{csv.suffix}")


def restart_window(restart_steps: int, log_every: int = 1) -> tuple[int, int]:
    """Steps [first, last) whose batches score a restart: the last quarter of its steps, and at least
    ``log_every`` steps so that the loss log has a row in it."""
    return max(0, restart_steps - max(log_every, restart_steps // 4)), restart_steps


def restart_score(log_csv, restart_steps: int, log_every: int = 1) -> float:
    """How well a restart fits its own training pairs: the median of its logged batch e_R^rel (deg)
    over :func:`restart_window` (training batches only: nothing held out)."""
    log_rows = read_loss_csv(log_csv)
    first, last = restart_window(restart_steps, log_every)
    keep = (log_rows["step"] >= first) & (log_rows["step"] < last)
    return float(np.median(log_rows["e_R_rel_deg_med"][keep]))


def choose_restart(run, seed: int, cfg: TrainConfig, out_path, log_csv) -> tuple[int, dict[int, float]]:
    """Train ``cfg.restarts`` runs for ``cfg.restart_steps`` steps each (``run(seed, resume, csv,
    stop_at=...)``, each resumable) and pick the one with the lowest :func:`restart_score`.

    Returns:
        (the chosen seed, {seed: score} of every restart in order).
    """
    scores = {}
    for k, s in enumerate(restart_seeds(seed, cfg.restarts)):
        ckpt, csv = restart_paths(out_path, log_csv, k)
        run(s, ckpt, csv, stop_at=cfg.restart_steps)
        scores[s] = restart_score(csv, cfg.restart_steps, cfg.log_every)
        log.info("stage 1 restart %d/%d (seed %d): batch e_R^rel %.1f deg over steps [%d, %d)", k + 1,
                 cfg.restarts, s, scores[s], *restart_window(cfg.restart_steps, cfg.log_every))
    best = min(scores, key=scores.get)
    log.info("stage 1 goes on with seed %d (restart scores %s)", best, {k: round(v, 1) for k, v in scores.items()})
    return best, scores


def train_stage1(stores, out_path, model_cfg: ModelConfig, cfg: TrainConfig,
                 aug_cfg: AugmentConfig | None = None, seed: int = 0, log_csv=None, ckpt_path=None,
                 stop_after: int | None = None, clouds=None) -> Path:
    """Train Phi_vp (+ Phi_depth) and write the final checkpoint to ``out_path``.

    Args:
        stores: Zarr stores that passed the quality gate (one per sequence).
        out_path: final checkpoint (``torch.load(weights_only=True)``-loadable, see
            :mod:`vpdr.train.checkpoint` for its keys).
        model_cfg, cfg, aug_cfg: network, training and augmentation options.
        seed: all randomness (initial weights, pairs, augmentation, jitter) derives from it.
        log_csv: loss CSV path. ckpt_path: periodic checkpoint to resume from (default
            ``<out_path stem>.resume.pt``; removed once the final checkpoint is written).
        stop_after: stop (without the final checkpoint) after this many steps of this call -- for
            tests of resuming.
        clouds: the sequences' fused clouds (PLY, aligned with ``stores``): needed with
            ``cfg.object_crop`` or background replacement (``cfg.background_*``).

    Returns:
        ``out_path``.
    """
    out_path = Path(out_path)
    aug_cfg = aug_cfg or AugmentConfig()
    stores = [Path(s) for s in stores]
    names = [sequence_name(s) for s in stores]
    if len(set(names)) != len(names):
        raise ValueError(f"train_stage1: two stores share a <category>/<sequence> name: {names}")
    views = data_config(model_cfg, cfg)
    clouds = [Path(c) for c in clouds] if clouds is not None and views.needs_clouds else None
    resume_path = Path(ckpt_path) if ckpt_path else out_path.with_suffix(".resume.pt")

    def signature(run_seed: int) -> str:
        return run_signature(stores=stores, model=model_cfg, train=cfg, augment=aug_cfg, seed=run_seed, stage=1,
                             **({"clouds": clouds} if clouds else {}))

    def run(run_seed: int, resume: Path, csv, stop_at: int | None = None, stop_after: int | None = None):
        resumable = Resumable(resume, signature(run_seed))
        torch.manual_seed(run_seed)
        model = VpDRNet(model_cfg)
        params = trunk_param_groups(model, ("pcl.",), cfg.trunk_lr_scale)
        scale = ScaleTracker(cfg.scale_momentum)
        data = PairBatches(stores, views, seed=run_seed, n_steps=cfg.steps, clouds=clouds)

        def step_fn(step, batch):
            return stage1_step(model, batch, [names[i] for i in batch["seq"].tolist()], scale, cfg, aug_cfg,
                               run_seed, step)

        last = fit(desc="stage 1", model=model, params=params, data=data, n_steps=cfg.steps, step_fn=step_fn,
                   cfg=cfg, resumable=resumable, log_csv=csv, stateful={"scale": scale},
                   set_mode=lambda: train_mode(model, cfg.freeze_trunk_bn), stop_after=stop_after,
                   stop_at=stop_at)
        return model, scale, data, resumable, last

    t0 = time.perf_counter()
    restarts = {}
    if cfg.restarts > 1:
        # Whether stage 1 leaves its plateau varies from seed to seed (the learning bench: 2 seeds of
        # 3 fit); so several seeds start, and the one whose training pairs fit best goes on.
        seed, restarts = choose_restart(run, seed, cfg, out_path, log_csv)
        if Resumable(resume_path, signature(seed)).load() is None:  # else the continuation resumes
            ckpt, csv = restart_paths(out_path, log_csv, list(restarts).index(seed))
            shutil.copyfile(ckpt, resume_path)
            if log_csv is not None:
                shutil.copyfile(csv, log_csv)
    model, scale, data, resumable, last = run(seed, resume_path, log_csv, stop_after=stop_after)
    if last < cfg.steps:
        return out_path  # stopped early on purpose (stop_after): no final checkpoint
    model.eval()
    def views_of(i):  # the frames as trained on: centred object crops when cropping
        return (lambda f: data.frame_input(i, f)["image"]) if views.object_crop else None

    e_R, turns = {}, {}
    for i, (n, s) in enumerate(zip(names, stores, strict=True) if cfg.monitor_frames else ()):
        p = predict_store_poses(model, s, cfg.monitor_frames, inputs=views_of(i))
        e_R[n] = float(np.median(relative_pose_errors(p["R"], p["T"], p["R_hat"], p["T_hat"])[0]))
        turns[n] = winding(p["R"], p["R_hat"])[0]
    if e_R:
        log.info("stage 1: median e_R^rel on the training sequences %s",
                 {k: round(v, 1) for k, v in e_R.items()})
        off = sorted(n for n, d in turns.items() if d != 1)
        if 3 * len(off) > len(turns):
            # the plateau of a category whose front and back look alike (README "Why stage 1's plateau")
            log.warning("stage 1: the answers of %d of %d training videos do not go round once per walk-around "
                        "(twice: %d, not at all: %d; e.g. %s): stage 1 has not fitted its videos; train.restarts "
                        "starts other seeds", len(off), len(turns), sum(d == 2 for d in turns.values()),
                        sum(d == 0 for d in turns.values()), ", ".join(off[:3]))
    save_checkpoint(out_path, model, model_cfg, last, {
        "stage": 1, "scale": scale.state_dict(), "sequences": names,
        "metric": [bool(m) for m in data.metric], "input": input_views(views),
        "K_train": training_intrinsics(stores, model_cfg.height, model_cfg.width, data),
        "train_e_R_rel_deg": e_R, "train_winding": turns, "seconds": time.perf_counter() - t0, "seed": seed,
        "restarts": restarts,
        # False: sigma_R / sigma_T were never trained (NoProb), so they are no confidence to rank by
        "prob": bool(cfg.prob)})
    resumable.remove()
    for k in range(len(restarts)):
        restart_paths(out_path, log_csv, k)[0].unlink(missing_ok=True)
    log.info("stage 1 done: %d steps in %.0f s", cfg.steps, time.perf_counter() - t0)
    return out_path
