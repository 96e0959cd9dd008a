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

Object crops and background replacement (``DataConfig.object_crop``, ``background_*``; measured
with benchmarks/bench_crops.py, 240x320 oracle stores, batches of 8 pairs at 96x128): whole frames
58 ms per batch uncached, 2.6 ms cached (132 kB per cached frame); object crops 61 / 12 ms (the
crop is cut per draw from the cached part of the frame that its jittered crops reach, 698 kB per
frame: the toy objects span most of the frame); with background replacement 200 / 24 ms (the object
mask is computed once per cached frame, ~12 ms; 581 kB per entry on average, the 36 kB
backgrounds of other sequences' frames included). The cache stays within
``cache_mb`` in every mode.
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

from vpdr.data.crops import (
    ObjectCloud,
    cloud_boxes,
    cloud_region,
    composite,
    crop_frame,
    crop_reach,
    expand_box,
    object_mask,
    random_texture,
    training_crop_box,
    whole_image_box,
)
from vpdr.data.dolly import dolly_crop
from vpdr.geometry import crop_intrinsics, scale_intrinsics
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
    object_crop: bool = False  # cut each frame to its object (the sequence's fused cloud projected with
    #   the frame's own camera, vpdr.data.crops.cloud_boxes) instead of resizing the whole frame; needs
    #   the clouds. Off until the learning bench has measured it
    crop_margin: float = 1.1  # the object box is enlarged by this factor before the aspect is fixed
    #   (the single-image test crops' synth.test_crop_margin)
    crop_scale_jitter: float = 0.1  # crop side times a log-uniform factor in [1 / (1 + j), 1 + j]
    crop_centre_jitter: float = 0.05  # crop centre moved by up to this times the crop's width / height
    background_other: float = 0.0  # probability that a frame's background is replaced by another
    #   sequence's frame, its own object painted out (scene-independent training; needs the clouds)
    background_texture: float = 0.0  # probability of a random texture as the background
    background_flat: float = 0.0  # probability of a flat random colour as the background
    mask_threshold: float = 0.03  # object mask: depth within this fraction of the cloud's size from the
    #   cloud (or inside its convex hull) is object, vpdr.data.crops.object_mask
    dolly_probability: float = 0.0  # probability that an object crop is re-rendered from its depth as a
    #   camera farther away along the ray to the object's centre would see it (vpdr.data.dolly; needs
    #   object_crop)
    dolly_range: tuple[float, float] = (1.0, 2.0)  # the distance factor, log-uniform in [lo, hi]
    first_sequences: int = 0  # batches before ``first_sequences_steps`` draw their pairs from the first
    #   this many stores only (0 = all stores from the start): a curriculum of sequences
    first_sequences_steps: int = 0  # the step from which every store is drawn
    far_pairs: float = 0.0  # share of pairs whose t' is drawn among the frames at least ``far_pair_deg``
    #   from t (the store's own relative rotation), else anywhere: views half a turn apart are the
    #   pairs that tell a car's front from its back (README "Why stage 1's plateau")
    far_pair_deg: float = 120.0

    def __post_init__(self):
        self.dolly_range = tuple(float(x) for x in self.dolly_range)

    @property
    def background(self) -> bool:
        """Whether any background replacement is on."""
        return self.background_other + self.background_texture + self.background_flat > 0

    @property
    def needs_clouds(self) -> bool:
        """Whether the loader needs the sequences' fused clouds (object crops, background replacement)."""
        return self.object_crop or self.background

    def validate(self) -> None:
        """Raise ValueError naming a field out of its range."""
        if self.crop_margin < 1.0:
            raise ValueError(f"crop_margin: must be >= 1, got {self.crop_margin}")
        for k in ("crop_scale_jitter", "crop_centre_jitter", "mask_threshold"):
            if getattr(self, k) < 0:
                raise ValueError(f"{k}: must be >= 0, got {getattr(self, k)}")
        probs = {k: getattr(self, k) for k in ("background_other", "background_texture", "background_flat")}
        if any(not 0 <= v <= 1 for v in probs.values()) or sum(probs.values()) > 1 + 1e-9:
            raise ValueError(f"background_*: probabilities in [0, 1] summing to <= 1 expected, got {probs}")
        if not 0 <= self.dolly_probability <= 1:
            raise ValueError(f"dolly_probability: expected [0, 1], got {self.dolly_probability}")
        if len(self.dolly_range) != 2 or not 1.0 <= self.dolly_range[0] <= self.dolly_range[1]:
            raise ValueError(f"dolly_range: expected [lo, hi] with 1 <= lo <= hi, got {list(self.dolly_range)}")
        if self.first_sequences < 0 or self.first_sequences_steps < 0:
            raise ValueError(f"first_sequences, first_sequences_steps: must be >= 0, got "
                             f"{self.first_sequences}, {self.first_sequences_steps}")
        if not 0 <= self.far_pairs <= 1 or not 0 <= self.far_pair_deg <= 180:
            raise ValueError(f"far_pairs: expected [0, 1], far_pair_deg [0, 180], got {self.far_pairs}, "
                             f"{self.far_pair_deg}")
        if self.dolly_probability > 0 and not self.object_crop:
            raise ValueError("dolly_probability > 0 needs object_crop: true (the farther view is made of the "
                             "object's crop)")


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


def _mask_stride(scale: float) -> int:
    """Object-mask stride for a frame shown at ``scale`` x its resolution (the mask's depth test
    need not be finer than the network input; stride 2 halves its cost, measured)."""
    return max(1, int(round(1.0 / scale)))


class PairBatches(torch.utils.data.Dataset):
    """Map-style dataset: item ``step`` is the whole batch of pairs for that training step.

    Each item is a dict of tensors with a leading (B, 2) pair dimension:
    ``image (B,2,3,h,w)``, ``depth (B,2,h,w)``, ``conf (B,2,h,w)``, ``K (B,2,3,3)``,
    ``R (B,2,3,3)``, ``T (B,2,3)``, ``frame (B,2)`` store frame indices, plus ``seq (B,)`` sequence
    index and ``metric (B,)`` bool (metric-scale sequences: KinectFusion-style; SfM ones are up to
    scale).

    With ``cfg.object_crop`` each frame is cut to its object (:mod:`vpdr.data.crops`: the fused
    cloud's box in that frame, enlarged and jittered like the test crops) and K follows the crop;
    with ``cfg.background_*`` the pixels off the reconstruction's object mask are replaced (another
    sequence's frame with its own object painted out, a random texture or a flat colour) and get
    conf 0. Their depth is kept: the geometry-aware augmentation then warps the new background like
    a surface at the old scene's depth instead of leaving holes, while conf 0 keeps it out of the
    depth loss. The random draws of frame ``k`` (0 = t, 1 = t') of pair ``b`` come from
    ``default_rng([seed, step, b, k, 1])``, so batches stay a pure function of (seed, step). The
    cache then holds, per frame, the part of the full-resolution frame that its jittered crops can
    reach (:func:`vpdr.data.crops.crop_reach`) and the object mask, and the crop is cut per draw.
    """

    def __init__(self, stores, cfg: DataConfig, seed: int, n_steps: int, clouds=None):
        """
        Args:
            stores: Zarr stores (local paths or URLs), one per sequence.
            cfg: loader options; seed: the batches' seed; n_steps: the dataset's length.
            clouds: the sequences' fused clouds (PLY, store world frame), aligned with ``stores``;
                needed with ``cfg.object_crop`` or background replacement, unused otherwise.
        """
        if not stores:
            raise ValueError("no usable stores to train from (all excluded by the quality gate?)")
        cfg.validate()
        self.stores = [str(s) for s in stores]
        self.cfg = cfg
        self.seed = seed
        self.n_steps = n_steps
        if cfg.needs_clouds:
            if clouds is None:
                raise ValueError("DataConfig.object_crop / background_*: pass the sequences' fused clouds "
                                 "(clouds=, one per store)")
            if len(clouds) != len(self.stores):
                raise ValueError(f"clouds: expected one per store ({len(self.stores)}), got {len(clouds)}")
        self.clouds = None if clouds is None else [str(c) for c in clouds]
        self._open: OrderedDict = OrderedDict()  # store index -> (handle, cameras), bounded
        self._objects: OrderedDict = OrderedDict()  # store index -> (boxes, ObjectCloud, centre), bounded alike
        self._cache: OrderedDict = OrderedDict()
        self._cache_bytes = 0
        self._angles: dict = {}  # store index -> (N, N) relative angles (deg), for far_pairs
        # Frame counts and scale flags are read once (tiny); frames are read per batch.
        self.n_frames = []
        self.metric = []
        self.image_sizes = []
        for s in self.stores:
            st = open_store(s)
            if len(st) < 2:
                raise ValueError(f"{s}: a store needs >= 2 frames for pairs, has {len(st)}")
            self.n_frames.append(len(st))
            self.metric.append(st.metric_scale)
            self.image_sizes.append(tuple(st["images"].shape[1:3]))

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

    def object_boxes(self, i: int) -> np.ndarray:
        """(N, 4) object box of every frame of store ``i`` (:func:`vpdr.data.crops.cloud_boxes`,
        pixel edges at the store's resolution); frames that do not see the cloud get the whole image."""
        return self._object(i)[0]

    def _object(self, i: int):
        if i not in self._objects:
            from vpdr.reconstruct.fuse import read_ply  # the clouds' reader (open3d), only with clouds

            points = read_ply(self.clouds[i])
            cam = self.cameras(i)
            boxes = cloud_boxes(points, cam["K"], cam["R"], cam["T"], self.image_sizes[i])
            lost = np.isnan(boxes).any(axis=1)
            if lost.any():
                log.warning("%s: %d of %d frames do not see the fused cloud; they are used whole",
                            self.stores[i], int(lost.sum()), len(boxes))
                boxes[lost] = whole_image_box(self.image_sizes[i])
            obj = ObjectCloud.from_points(points) if self.cfg.background else None
            # the object's centre (store world frame): the dolly moves cameras along the ray to it
            self._objects[i] = (boxes, obj, np.median(points, axis=0))
            if len(self._objects) > OPEN_STORES:
                self._objects.popitem(last=False)
        self._objects.move_to_end(i)
        return self._objects[i]

    def _cached(self, key, make):
        """The cache entry ``key`` (a dict of arrays), made by ``make()`` on a miss; LRU within cache_mb."""
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        hit = make()
        nbytes = sum(v.nbytes for v in hit.values())
        if nbytes <= self.cfg.cache_mb * 2**20:
            self._cache[key] = hit
            self._cache_bytes += nbytes
            while self._cache_bytes > self.cfg.cache_mb * 2**20:
                _, old = self._cache.popitem(last=False)
                self._cache_bytes -= sum(v.nbytes for v in old.values())
        return hit

    def _resized(self, i: int, f: int) -> dict:
        """Frame ``f`` of store ``i`` resized whole to the network input (+ its object mask with
        background replacement)."""
        (_, cam, arr), cfg = self._opened(i), self.cfg
        image, D, C = arr["images"][f], arr["D"][f], arr["D_conf"][f]
        r = _resize_frame(image, cam["K"][f], cfg.height, cfg.width, D, C)
        hit = {"image_u8": r["image"], "K": torch.from_numpy(r["K"]).float(),
               "depth": torch.from_numpy(r["depth"]), "conf": torch.from_numpy(r["conf"]),
               "R": torch.from_numpy(cam["R"][f]).float(), "T": torch.from_numpy(cam["T"][f]).float()}
        if cfg.background:
            m = object_mask(D, C, cam["K"][f], cam["R"][f], cam["T"][f], self._object(i)[1], cfg.mask_threshold,
                            stride=_mask_stride(cfg.width / D.shape[1]))
            hit["mask"] = cv2.resize(m.astype(np.uint8), (cfg.width, cfg.height),
                                     interpolation=cv2.INTER_NEAREST) > 0
        return hit

    def _reach(self, i: int, f: int) -> dict:
        """The part of frame ``f`` of store ``i`` that its jittered crops read, at full resolution."""
        (_, cam, arr), cfg = self._opened(i), self.cfg
        box = self.object_boxes(i)[f]
        x0, y0, x1, y1 = crop_reach(box, cfg.crop_margin, cfg.height / cfg.width, cfg.crop_scale_jitter,
                                    cfg.crop_centre_jitter, cfg.width, self.image_sizes[i])
        K = crop_intrinsics(cam["K"][f], x0, y0)
        hit = {"image_u8": np.ascontiguousarray(arr["images"][f, y0:y1, x0:x1]),
               "depth": np.ascontiguousarray(arr["D"][f, y0:y1, x0:x1]),
               "conf": np.ascontiguousarray(arr["D_conf"][f, y0:y1, x0:x1]),
               "K_src": K, "box": box - np.array([x0, y0, x0, y0], np.float64),
               "R": torch.from_numpy(cam["R"][f]).float(), "T": torch.from_numpy(cam["T"][f]).float()}
        if cfg.background:
            c = expand_box(box, cfg.crop_margin, cfg.height / cfg.width)
            hit["mask"] = object_mask(hit["depth"], hit["conf"], K, cam["R"][f], cam["T"][f], self._object(i)[1],
                                      cfg.mask_threshold, stride=_mask_stride(cfg.width / (c[2] - c[0])))
        return hit

    def frame_input(self, i: int, f: int, rng: np.random.Generator | None = None) -> dict:
        """Frame ``f`` of store ``i`` as network input: image (3, h, w) float in [0, 1], depth, conf
        (h, w), K (3, 3) for the resized image, R (3, 3), T (3,) (cached, see ``DataConfig.cache_mb``).

        With object crops or background replacement, ``rng`` draws the crop's jitter and the
        background (None: the centred crop, no replacement); see :meth:`frame_arrays`.
        """
        if self.cfg.object_crop or self.cfg.background:
            x = self.frame_arrays(i, f, rng)
            return {"K": torch.from_numpy(x["K"]).float(), "depth": torch.from_numpy(x["depth"]),
                    "conf": torch.from_numpy(x["conf"]), "R": x["R"], "T": x["T"],
                    "image": _image_tensor(x["image"])}
        hit = self._cached((i, f), lambda: self._resized(i, f))
        out = {k: v for k, v in hit.items() if k != "image_u8"}
        out["image"] = _image_tensor(hit["image_u8"])
        return out

    def frame_arrays(self, i: int, f: int, rng: np.random.Generator | None = None) -> dict:
        """Frame ``f`` of store ``i`` at the network input size, as arrays (object crop and
        background replacement applied as configured).

        Args:
            rng: draws, in this order, the crop's scale and centre jitter (three uniforms, always
                drawn with ``object_crop``), the background (one uniform, then what the chosen
                kind needs) and the farther view (two uniforms when ``dolly_probability`` > 0); None =
                the centred crop without jitter, no background replacement, no farther view.

        Returns:
            dict: ``image`` (h, w, 3) uint8, ``K`` (3, 3) float64, ``depth``, ``conf`` (h, w) float32,
            ``R`` (3, 3), ``T`` (3,) float32 tensors (T of the moved camera for a farther view:
            :func:`vpdr.data.dolly.dolly_crop`); with background replacement also ``mask``
            (h, w) bool (the object) and ``background`` ((h, w, 3) uint8 put behind it, or None).
        """
        cfg = self.cfg
        if cfg.object_crop:
            src = self._cached((i, f), lambda: self._reach(i, f))
            box = training_crop_box(src["box"], cfg.crop_margin, cfg.height / cfg.width, rng, cfg.crop_scale_jitter,
                                    cfg.crop_centre_jitter)
        else:
            src = self._cached((i, f), lambda: self._resized(i, f))
        bg = self._background(i, rng) if cfg.background and rng is not None else None
        factor = self._dolly_factor(rng)  # None unless object_crop (DataConfig.validate)
        if not cfg.object_crop:
            out = {"image": src["image_u8"], "K": src["K"].double().numpy(), "depth": src["depth"].numpy(),
                   "conf": src["conf"].numpy()}
            mask = src.get("mask")
        else:
            if factor is None:
                c = crop_frame(src["image_u8"], src["K_src"], box, (cfg.height, cfg.width), src["depth"],
                               src["conf"], src.get("mask"))
            else:
                cam = self.cameras(i)
                centre = cam["R"][f] @ self._object(i)[2] + cam["T"][f]
                c = dolly_crop(src["image_u8"], src["K_src"], box, (cfg.height, cfg.width), factor, centre,
                               src["depth"], src["conf"], src.get("mask"))
            out = {k: c[k] for k in ("image", "K", "depth", "conf")}
            mask = c.get("mask")
        out["R"], out["T"] = src["R"], src["T"]
        if factor is not None:
            out["T"] = src["T"] + torch.from_numpy(c["dT"]).float()
        if cfg.background:
            if bg is not None:
                out["image"] = composite(out["image"], mask, bg)
                out["conf"] = np.where(mask, out["conf"], np.float32(0))
            out["mask"], out["background"] = mask, bg
        return out

    def _dolly_factor(self, rng: np.random.Generator | None) -> float | None:
        """The distance factor of a frame's farther view, or None (the plain crop). Two uniforms are
        drawn whenever ``dolly_probability`` > 0, so later draws do not depend on the outcome."""
        p = self.cfg.dolly_probability
        if rng is None or p <= 0:
            return None
        u, v = rng.uniform(size=2)
        lo, hi = self.cfg.dolly_range
        factor = float(np.exp(np.log(lo) + v * (np.log(hi) - np.log(lo))))
        return factor if u < p and factor > 1.0 else None

    def _scene_without_object(self, j: int, g: int) -> np.ndarray:
        """Frame ``g`` of store ``j`` resized whole to the network input, its own object painted out.

        The other sequence's object would be a second object of the category in the training view
        whose pose the pair's labels say nothing about (a distractor the head can lock onto). Its
        silhouette (the fused cloud projected with the frame's camera, :func:`cloud_region`, a
        superset of the object: no depth test) is dilated by 2 pixels at the input size (edges,
        anti-aliasing) and filled from the surrounding scene by OpenCV's Telea in-painting.
        """
        cfg = self.cfg
        (_, cam, arr) = self._opened(j)
        image = arr["images"][g]
        region = cloud_region(self._object(j)[1].points, cam["K"][g], cam["R"][g], cam["T"][g], image.shape[:2])
        small = cv2.resize(image, (cfg.width, cfg.height), interpolation=cv2.INTER_AREA)
        m = cv2.resize(region.astype(np.uint8), (cfg.width, cfg.height), interpolation=cv2.INTER_NEAREST)
        m = cv2.dilate(m, np.ones((5, 5), np.uint8))
        return cv2.inpaint(np.ascontiguousarray(small), m, 3, cv2.INPAINT_TELEA)

    def _background(self, i: int, rng: np.random.Generator) -> np.ndarray | None:
        """The background drawn for a frame of store ``i`` ((h, w, 3) uint8), or None (kept)."""
        cfg = self.cfg
        h, w = cfg.height, cfg.width
        u = rng.uniform()
        if u < cfg.background_other:
            n = len(self.stores)
            j = int(rng.integers(n - 1)) if n > 1 else 0
            j = j + 1 if n > 1 and j >= i else j  # another sequence when there is one
            g = int(rng.integers(self.n_frames[j]))

            def whole():
                return {"image_u8": self._scene_without_object(j, g)}

            return self._cached(("background", j, g), whole)["image_u8"]
        u -= cfg.background_other
        if u < cfg.background_texture:
            return random_texture(rng, h, w)
        u -= cfg.background_texture
        if u < cfg.background_flat:
            return np.broadcast_to(rng.integers(0, 256, 3).astype(np.uint8), (h, w, 3))
        return None

    def draw_rng(self, step: int, pair: int, frame: int) -> np.random.Generator | None:
        """The generator of frame ``frame`` (0 = t, 1 = t') of pair ``pair`` of batch ``step`` (None
        when nothing is drawn per frame: no object crop, no background replacement)."""
        if not (self.cfg.object_crop or self.cfg.background):
            return None
        return np.random.default_rng([self.seed, int(step), int(pair), int(frame), 1])

    def draw_pairs(self, step: int) -> list[tuple[int, int, int]]:
        """The (store, t, t') triples of batch ``step`` (a pure function of seed and step)."""
        rng = np.random.default_rng([self.seed, int(step)])
        far_rng = np.random.default_rng([self.seed, int(step), 1])
        cfg = self.cfg
        n_stores = len(self.stores)
        if cfg.first_sequences and step < cfg.first_sequences_steps:
            n_stores = min(n_stores, cfg.first_sequences)
        out = []
        for _ in range(cfg.batch_size):
            si = int(rng.integers(n_stores))
            n = self.n_frames[si]
            t = int(rng.integers(n))
            if cfg.max_frame_gap > 0:
                lo, hi = max(0, t - cfg.max_frame_gap), min(n - 1, t + cfg.max_frame_gap)
                u = int(rng.integers(lo, hi))
                u = u + 1 if u >= t else u  # any frame of the window but t
            else:
                u = int(rng.integers(n - 1))
                u = u + 1 if u >= t else u
            # a stream of its own: the stores, t and the other pairs stay those of the plain draws
            if cfg.far_pairs > 0 and far_rng.random() < cfg.far_pairs:
                far = np.flatnonzero(self.relative_angles(si)[t] >= cfg.far_pair_deg)
                if len(far):
                    u = int(far[far_rng.integers(len(far))])
            out.append((si, t, u))
        return out

    def relative_angles(self, i: int) -> np.ndarray:
        """(N, N) angle (deg) of the relative rotation R_u R_t^T between store ``i``'s frames (its own
        poses), computed once per store."""
        if i not in self._angles:
            R = self.cameras(i)["R"].astype(np.float64)
            rel = np.einsum("uij,tkj->utik", R, R)  # R_u R_t^T
            cos = (np.trace(rel, axis1=-2, axis2=-1) - 1.0) / 2.0
            self._angles[i] = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
        return self._angles[i]

    def __getitem__(self, step: int) -> dict:
        items = []
        for b, (si, t, u) in enumerate(self.draw_pairs(step)):
            pair = [self.frame_input(si, f, self.draw_rng(step, b, k)) for k, f in enumerate((t, u))]
            items.append({k: torch.stack([p[k] for p in pair]) for k in pair[0]}
                         | {"seq": torch.tensor(si), "metric": torch.tensor(self.metric[si]),
                            "frame": torch.tensor([t, u])})
        return {k: torch.stack([it[k] for it in items]) for k in items[0]}
