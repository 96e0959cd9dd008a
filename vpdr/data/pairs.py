"""Siamese pairs (t, t') from the same sequence, streamed from the stores.

Batches are a pure function of ``(seed, step)`` (:class:`PairBatches` is a map-style dataset
indexed by the training step), so a training killed at step k and resumed from its checkpoint
sees exactly the batches an uninterrupted run would, and DataLoader workers can prefetch.
Stores are opened lazily and only the frames of the current batch are read, so memory does not
grow with the number of sequences.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from vpdr.geometry import scale_intrinsics
from vpdr.io import open_store

log = logging.getLogger(__name__)


@dataclass
class DataConfig:
    """How frames become network inputs and how pairs are drawn."""

    height: int = 60  # network input height (pixels); frames are resized to it
    width: int = 80  # network input width
    batch_size: int = 8  # pairs per batch (2 * batch_size images)
    max_frame_gap: int = 0  # t' is within this many store frames of t (0: anywhere in the sequence)
    num_workers: int = 0  # DataLoader worker processes


def list_usable_stores(stores, quality_files=None) -> list[Path]:
    """The stores whose quality gate said ``ok`` (all stores when no quality files are given).

    Args:
        stores: paths of Zarr stores.
        quality_files: matching per-sequence quality JSON files (``{"status": "ok"|"excluded"}``).
    """
    stores = [Path(s) for s in stores]
    if quality_files is None:
        return stores
    out = []
    for s, q in zip(stores, quality_files, strict=True):
        info = json.loads(Path(q).read_text())
        if info.get("status") == "ok":
            out.append(s)
        else:
            log.info("skipping %s: %s", s, info.get("reason", "excluded"))
    return out


def frame_to_input(image: np.ndarray, K: np.ndarray, height: int, width: int, depth=None, conf=None):
    """Resize a frame to the network input size, adjusting K (and depth, confidence) to match.

    Args:
        image: (H, W, 3) uint8 RGB; K: (3, 3); depth, conf: optional (H, W) float32.

    Returns:
        dict: image (3, h, w) float32 in [0, 1], K (3, 3) float32, and depth/conf (h, w) when given
        (nearest-neighbour resized, so no depth is invented across object edges).
    """
    H, W = image.shape[:2]
    out = {
        "image": torch.from_numpy(
            cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA).transpose(2, 0, 1).copy()
        ).float() / 255.0,
        "K": torch.from_numpy(scale_intrinsics(np.asarray(K, np.float64), width / W, height / H)).float(),
    }
    if depth is not None:
        out["depth"] = torch.from_numpy(cv2.resize(depth, (width, height), interpolation=cv2.INTER_NEAREST))
    if conf is not None:
        out["conf"] = torch.from_numpy(cv2.resize(conf, (width, height), interpolation=cv2.INTER_NEAREST))
    return out


class PairBatches(torch.utils.data.Dataset):
    """Map-style dataset: item ``step`` is the whole batch of pairs for that training step.

    Each item is a dict of tensors with a leading (B, 2) pair dimension:
    ``image (B,2,3,h,w)``, ``depth (B,2,h,w)``, ``conf (B,2,h,w)``, ``K (B,2,3,3)``,
    ``R (B,2,3,3)``, ``T (B,2,3)``, plus ``seq (B,)`` sequence index and ``metric (B,)`` bool
    (metric-scale sequences: KinectFusion-style; SfM ones are up to scale).
    """

    def __init__(self, stores, cfg: DataConfig, seed: int, n_steps: int):
        if not stores:
            raise ValueError("no usable stores to train from (all excluded by the quality gate?)")
        self.stores = [str(s) for s in stores]
        self.cfg = cfg
        self.seed = seed
        self.n_steps = n_steps
        self._handles: dict[str, object] = {}
        # Frame counts and scale flags are read once (tiny); frames are read per batch.
        self.n_frames = []
        self.metric = []
        for s in self.stores:
            st = open_store(s)
            if len(st) < 2:
                raise ValueError(f"{s}: a store needs >= 2 frames for pairs, has {len(st)}")
            self.n_frames.append(len(st))
            self.metric.append(st.metric_scale)

    def __len__(self) -> int:
        return self.n_steps

    def _store(self, i: int):
        s = self.stores[i]
        if s not in self._handles:  # opened lazily in each worker process
            self._handles[s] = open_store(s)
        return self._handles[s]

    def __getitem__(self, step: int) -> dict:
        rng = np.random.default_rng([self.seed, int(step)])
        cfg = self.cfg
        items = []
        for _ in range(cfg.batch_size):
            si = int(rng.integers(len(self.stores)))
            n = self.n_frames[si]
            t = int(rng.integers(n))
            if cfg.max_frame_gap > 0:
                lo, hi = max(0, t - cfg.max_frame_gap), min(n - 1, t + cfg.max_frame_gap)
                u = int(rng.integers(lo, hi))
                u = u + 1 if u >= t else u  # any frame of the window but t
            else:
                u = int(rng.integers(n - 1))
                u = u + 1 if u >= t else u
            st = self._store(si)
            pair = []
            for f in (t, u):
                fr = st.frame(f)
                x = frame_to_input(fr["image"], fr["K"], cfg.height, cfg.width, fr["D"], fr["D_conf"])
                x["R"] = torch.from_numpy(fr["R"]).float()
                x["T"] = torch.from_numpy(fr["T"]).float()
                pair.append(x)
            items.append({k: torch.stack([p[k] for p in pair]) for k in pair[0]}
                         | {"seq": torch.tensor(si), "metric": torch.tensor(self.metric[si])})
        return {k: torch.stack([it[k] for it in items]) for k in items[0]}
