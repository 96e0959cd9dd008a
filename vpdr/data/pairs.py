"""Siamese pairs (t, t') from the same sequence, streamed from the stores.

Batches are a pure function of ``(seed, step)`` (:class:`PairBatches` is a map-style dataset
indexed by the training step), so a training killed at step k and resumed from its checkpoint
sees exactly the batches an uninterrupted run would, and DataLoader workers can prefetch.
Stores are opened lazily and only the frames of the current batch are read; resized frames are
kept in a cache of bounded size (``DataConfig.cache_mb``), so memory does not grow with the number
of sequences while a small training set is read from disk only once.

Loading cost (measured on the toy car store, 240x320 frames): every Zarr array read costs ~0.9 ms
whatever its size, so a frame reads only the three arrays it needs (image, D, D_conf; the cameras
of a store are read once, together) and resizing costs 0.2 ms: ~4 ms per uncached frame instead of
the ~8.5 ms of ``Store.frame`` (8 arrays), ~0.1 ms per cached one.
"""

from __future__ import annotations

import json
import logging
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from vpdr.geometry import scale_intrinsics
from vpdr.io import open_store
from vpdr.io.store import is_url

log = logging.getLogger(__name__)

OPEN_STORES = 64  # stores kept open (with their cameras) per dataset copy


@dataclass
class DataConfig:
    """How frames become network inputs and how pairs are drawn."""

    height: int = 60  # network input height (pixels); frames are resized to it
    width: int = 80  # network input width
    batch_size: int = 8  # pairs per batch (2 * batch_size images)
    max_frame_gap: int = 0  # t' is within this many store frames of t (0: anywhere in the sequence)
    num_workers: int = 0  # DataLoader worker processes
    cache_mb: float = 256.0  # resized frames kept in memory per dataset copy (each DataLoader worker
    #   has its own), least recently used dropped first; 0 = read every frame from its store


def list_usable_stores(stores, quality_files=None, storage_options: dict | None = None) -> list:
    """The stores whose quality gate said ``ok`` (all stores when no quality files are given).

    Args:
        stores: local paths or fsspec URLs (``s3://...``, ``file://...``) of Zarr stores.
        quality_files: matching per-sequence quality JSON files (``{"status": "ok"|"excluded"}``),
            local paths or fsspec URLs.
        storage_options: passed to fsspec for URLs (as in :func:`vpdr.io.open_store`).

    Returns:
        The usable stores in the given order: ``Path`` for local paths, the URL string unchanged for
        URLs (``Path("s3://b/x")`` would collapse the ``//`` and break the URL).
    """
    stores = [s if is_url(s) else Path(s) for s in map(_fspath, stores)]
    if quality_files is None:
        return stores
    out = []
    for s, q in zip(stores, quality_files, strict=True):
        info = json.loads(_read_text(_fspath(q), storage_options))
        if info.get("status") == "ok":
            out.append(s)
        else:
            log.info("skipping %s: %s", s, info.get("reason", "excluded"))
    return out


def _fspath(p):
    return p if isinstance(p, str) else str(Path(p))


def _read_text(path: str, storage_options: dict | None) -> str:
    if not is_url(path):
        return Path(path).read_text()
    import fsspec  # a dependency of zarr's FsspecStore; only needed for URLs

    with fsspec.open(path, "rt", **(storage_options or {})) as f:
        return f.read()


def _resize_frame(image: np.ndarray, K: np.ndarray, height: int, width: int, depth=None, conf=None) -> dict:
    """NumPy part of :func:`frame_to_input`: image (h, w, 3) uint8, K (3, 3) float64, depth/conf (h, w)."""
    H, W = image.shape[:2]
    out = {"image": cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA),
           "K": scale_intrinsics(np.asarray(K, np.float64), width / W, height / H)}
    if depth is not None:
        out["depth"] = cv2.resize(depth, (width, height), interpolation=cv2.INTER_NEAREST)
    if conf is not None:
        out["conf"] = cv2.resize(conf, (width, height), interpolation=cv2.INTER_NEAREST)
    return out


def _image_tensor(image_u8: np.ndarray) -> torch.Tensor:
    """(h, w, 3) uint8 -> (3, h, w) float32 in [0, 1]."""
    return torch.from_numpy(np.ascontiguousarray(image_u8.transpose(2, 0, 1))).float() / 255.0


def frame_to_input(image: np.ndarray, K: np.ndarray, height: int, width: int, depth=None, conf=None):
    """Resize a frame to the network input size, adjusting K (and depth, confidence) to match.

    Args:
        image: (H, W, 3) uint8 RGB; K: (3, 3); depth, conf: optional (H, W) float32.

    Returns:
        dict: image (3, h, w) float32 in [0, 1], K (3, 3) float32, and depth/conf (h, w) when given
        (nearest-neighbour resized, so no depth is invented across object edges).
    """
    r = _resize_frame(image, K, height, width, depth, conf)
    out = {"image": _image_tensor(r["image"]), "K": torch.from_numpy(r["K"]).float()}
    for k in ("depth", "conf"):
        if k in r:
            out[k] = torch.from_numpy(r[k])
    return out


class PairBatches(torch.utils.data.Dataset):
    """Map-style dataset: item ``step`` is the whole batch of pairs for that training step.

    Each item is a dict of tensors with a leading (B, 2) pair dimension:
    ``image (B,2,3,h,w)``, ``depth (B,2,h,w)``, ``conf (B,2,h,w)``, ``K (B,2,3,3)``,
    ``R (B,2,3,3)``, ``T (B,2,3)``, ``frame (B,2)`` store frame indices, plus ``seq (B,)`` sequence
    index and ``metric (B,)`` bool (metric-scale sequences: KinectFusion-style; SfM ones are up to
    scale).
    """

    def __init__(self, stores, cfg: DataConfig, seed: int, n_steps: int):
        if not stores:
            raise ValueError("no usable stores to train from (all excluded by the quality gate?)")
        self.stores = [str(s) for s in stores]
        self.cfg = cfg
        self.seed = seed
        self.n_steps = n_steps
        self._open: OrderedDict = OrderedDict()  # store index -> (handle, cameras), bounded
        self._cache: OrderedDict = OrderedDict()
        self._cache_bytes = 0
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

    def _opened(self, i: int):
        # Opened lazily (in each worker process); at most OPEN_STORES kept open with their cameras.
        if i not in self._open:
            st = open_store(self.stores[i])
            # array handles kept: looking an array up in its group re-reads its metadata
            self._open[i] = (st, {k: st[k][...] for k in ("K", "R", "T")},
                             {k: st[k] for k in ("images", "D", "D_conf")})
            if len(self._open) > OPEN_STORES:
                self._open.popitem(last=False)
        self._open.move_to_end(i)
        return self._open[i]

    def cameras(self, i: int) -> dict:
        """K (N, 3, 3), R (N, 3, 3), T (N, 3) of store ``i`` (read together, once while it stays open)."""
        return self._opened(i)[1]

    def frame_input(self, i: int, f: int) -> dict:
        """Frame ``f`` of store ``i`` as network input: image (3, h, w) float in [0, 1], depth, conf
        (h, w), K (3, 3) for the resized image, R (3, 3), T (3,) (cached, see ``DataConfig.cache_mb``)."""
        key = (i, f)
        hit = self._cache.get(key)
        if hit is None:
            (_, cam, arr), cfg = self._opened(i), self.cfg
            r = _resize_frame(arr["images"][f], cam["K"][f], cfg.height, cfg.width, arr["D"][f],
                              arr["D_conf"][f])
            hit = {"image_u8": r["image"], "K": torch.from_numpy(r["K"]).float(),
                   "depth": torch.from_numpy(r["depth"]), "conf": torch.from_numpy(r["conf"]),
                   "R": torch.from_numpy(cam["R"][f]).float(), "T": torch.from_numpy(cam["T"][f]).float()}
            nbytes = sum(v.nbytes for v in hit.values())
            if nbytes <= self.cfg.cache_mb * 2**20:
                self._cache[key] = hit
                self._cache_bytes += nbytes
                while self._cache_bytes > self.cfg.cache_mb * 2**20:
                    _, old = self._cache.popitem(last=False)
                    self._cache_bytes -= sum(v.nbytes for v in old.values())
        else:
            self._cache.move_to_end(key)
        out = {k: v for k, v in hit.items() if k != "image_u8"}
        out["image"] = _image_tensor(hit["image_u8"])
        return out

    def draw_pairs(self, step: int) -> list[tuple[int, int, int]]:
        """The (store, t, t') triples of batch ``step`` (a pure function of seed and step)."""
        rng = np.random.default_rng([self.seed, int(step)])
        cfg = self.cfg
        out = []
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
            out.append((si, t, u))
        return out

    def __getitem__(self, step: int) -> dict:
        items = []
        for si, t, u in self.draw_pairs(step):
            pair = [self.frame_input(si, f) for f in (t, u)]
            items.append({k: torch.stack([p[k] for p in pair]) for k in pair[0]}
                         | {"seq": torch.tensor(si), "metric": torch.tensor(self.metric[si]),
                            "frame": torch.tensor([t, u])})
        return {k: torch.stack([it[k] for it in items]) for k in items[0]}
