"""The two test protocols of the paper, as arrays.

- **single-image** (Pascal3D protocol): crops of unseen instances with poses for the network's
  standard intrinsics. T_G is fitted on a held-out annotated part (the first ``fit_fraction`` of
  the images) and applied to the rest.
- **held-out sequences** (LDOS / FrC protocol): frames of sequences not trained on, with their
  ground-truth poses in the category's canonical frame; T_G is fitted on the test set itself.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import open3d as o3d

from vpdr.io import sequence as seqio


@dataclass
class TestSet:
    """Images with ground truth (canonical category frame, metres).

    Attributes:
        name: ``single-image`` or ``heldout-sequences``.
        images: (N, H, W, 3) uint8; K: (N, 3, 3) intrinsics (OpenCV pixel centres).
        R: (N, 3, 3), T: (N, 3) ground-truth world-to-camera poses.
        fit: (N,) bool, images whose predictions fit T_G; test: (N,) bool, images that are scored.
        instance: (N,) int index into ``clouds``; clouds: GT point clouds (P, 3), canonical frame.
        masks: (N, H, W) bool object masks; depth: optional (N, H, W) float32 GT depth (metres).
        group: (N,) int, the sequence of each frame (relative errors use pairs within groups
            for held-out sequences, all pairs for single images).
        errors: annotations and files of a folder test set that could not be used, one line each
            naming the file and image (:func:`load_folder_testset`); the other images are scored.
        units: of T and the clouds (folder test sets: ``CAD units`` for Pascal3D+, ``SfM units``
            for CO3D; their absolute errors fit T_G with a scale).
    """

    name: str
    images: np.ndarray
    K: np.ndarray
    R: np.ndarray
    T: np.ndarray
    fit: np.ndarray
    test: np.ndarray
    instance: np.ndarray
    clouds: list[np.ndarray] = field(default_factory=list)
    masks: np.ndarray | None = None
    depth: np.ndarray | None = None
    group: np.ndarray | None = None
    errors: list[str] = field(default_factory=list)
    units: str = "metres"

    def __len__(self) -> int:
        return len(self.images)


def _read_points(path) -> np.ndarray:
    return np.asarray(o3d.io.read_point_cloud(str(path)).points)


def load_single_image(testset_dir, fit_fraction: float = 0.5) -> TestSet:
    """Load a synthetic single-image test set (``vpdr.synth.generate_testset``'s layout)."""
    d = Path(testset_dir)
    ann = json.loads((d / "annotations.json").read_text())
    imgs = ann["images"]
    if not imgs:
        raise ValueError(f"{d}: empty test set")
    ids = sorted({str(a["instance"]) for a in imgs})
    images = np.stack([seqio.read_rgb(d / a["file"]) for a in imgs])
    masks = []
    for a in imgs:
        mpath = d / "masks" / Path(a["file"]).name
        masks.append(seqio.read_rgb(mpath)[..., 0] > 127 if mpath.exists() else np.ones(images.shape[1:3], bool))
    n = len(imgs)
    fit = np.zeros(n, bool)
    fit[: int(round(fit_fraction * n))] = True
    return TestSet(
        name="single-image", images=images,
        K=np.array([a["K"] for a in imgs], np.float64), R=np.array([a["R"] for a in imgs], np.float64),
        T=np.array([a["T"] for a in imgs], np.float64), fit=fit, test=~fit,
        instance=np.array([ids.index(str(a["instance"])) for a in imgs]),
        clouds=[_read_points(d / "instances" / i / seqio.POINTS) for i in ids],
        masks=np.stack(masks), group=np.zeros(n, int))


def _folder_crop(r, size: tuple[int, int], margin: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One record of a folder test set as a single-image crop: (image (h, w, 3), K (3, 3), mask (h, w))."""
    from vpdr.data.crops import crop_frame, expand_box, mask_box, whole_image_box
    from vpdr.testsets import check_box

    img = seqio.read_rgb(r.image)
    H, W = img.shape[:2]
    if r.image_hw is not None and tuple(r.image_hw) != (H, W):
        raise ValueError(f"the annotation gives {r.image_hw[1]}x{r.image_hw[0]} pixels, {r.image} has {W}x{H}")
    mask = np.ones((H, W), bool)
    if r.mask is not None:
        raw = cv2.imread(str(r.mask), cv2.IMREAD_GRAYSCALE)
        if raw is None:
            raise ValueError(f"{r.mask}: mask missing or unreadable")
        if raw.shape != (H, W):
            raise ValueError(f"{r.mask}: mask of {raw.shape[1]}x{raw.shape[0]} pixels, the image has {W}x{H}")
        mask = raw > 127
    box = r.box if r.box is not None else (mask_box(mask) if r.box_from_mask and mask.any() else None)
    whole = whole_image_box((H, W))
    h, w = size
    # a box that is the whole image (or none): the image is the object's crop already, no margin
    if box is None or np.allclose(check_box(box, (H, W)), whole, atol=1e-6):
        cut = expand_box(whole, 1.0, h / w)
    else:
        cut = expand_box(box, margin, h / w)
    if (H, W) == (h, w) and np.allclose(cut, whole, atol=1e-6):
        return img, r.K, mask
    c = crop_frame(img, r.K, cut, (h, w), mask=mask)
    return c["image"], c["K"], c["mask"]


def load_folder_testset(folder, fit_fraction: float = 0.5, size: tuple[int, int] = (96, 128), margin: float = 1.1,
                        fmt: str = "auto", category: str | None = None, cloud_points: int = 10000) -> TestSet:
    """A user's single-image test set (:mod:`vpdr.testsets`: plain, Pascal3D+ or CO3D) as the
    synthetic one is: crops of ``size`` (h, w) around each object's box, K following the crop.

    Each annotated box is enlarged ``margin`` times about its centre and widened to the aspect
    ``h / w``, as the synthetic test set's mask boxes are (:func:`vpdr.synth.testset.generate_testset`);
    an image without a box, or whose box is the whole image, is the object's crop already (resized
    to ``size`` if it has another size). Poses stay as annotated (they do not depend on the crop).
    The first ``fit_fraction`` of the usable images, in the format's order, fit T_G.

    A record that cannot be used (annotation unreadable or of the wrong shape, R not a rotation,
    image or mask missing or of another size, box empty or outside the image) is left out and named
    in ``errors`` with its file and image; the others are scored. A missing or unreadable cloud
    leaves its images scored for pose only (their cloud is empty; also named in ``errors``).

    Args:
        cloud_points: samples taken from a mesh cloud (Pascal3D+ CAD models).

    Raises:
        ValueError when no image is usable (naming the first reasons).
    """
    from vpdr.testsets import read_cloud, read_testset

    if len(size) != 2 or min(size) < 1:
        raise ValueError(f"size: expected (height, width) in pixels, got {size}")
    fts = read_testset(folder, fmt, category)
    errors = list(fts.errors)
    kept, images, Ks, masks = [], [], [], []
    for r in fts.images:
        try:
            im, K, m = _folder_crop(r, tuple(size), margin)
        except ValueError as e:
            errors.append(f"{r.name}: {e}")
            continue
        kept.append(r)
        images.append(im)
        Ks.append(K)
        masks.append(m)
    if not kept:
        raise ValueError(f"{folder}: no usable test image ({len(errors)} left out; first: {'; '.join(errors[:3])})")
    ids = sorted({r.instance for r in kept if r.instance is not None})
    clouds = []
    for i in ids:
        try:
            if i not in fts.clouds:
                raise ValueError("no point cloud")
            clouds.append(read_cloud(fts.clouds[i], cloud_points))
        except ValueError as e:
            clouds.append(np.zeros((0, 3)))
            errors.append(f"{folder}: instance {i}: {e} (its images are scored for pose only)")
    clouds.append(np.zeros((0, 3)))  # images of no instance
    n = len(kept)
    fit = np.zeros(n, bool)
    fit[: int(round(fit_fraction * n))] = True
    return TestSet(
        name="single-image", images=np.stack(images), K=np.stack(Ks).astype(np.float64),
        R=np.stack([r.R for r in kept]), T=np.stack([r.T for r in kept]), fit=fit, test=~fit,
        instance=np.array([ids.index(r.instance) if r.instance is not None else len(ids) for r in kept]),
        clouds=clouds, masks=np.stack(masks), group=np.zeros(n, int), errors=errors, units=fts.units)


def load_heldout_sequences(seq_dirs, gt_dirs, frames_per_sequence: int, seed: int) -> TestSet:
    """Frames of held-out sequences (``frames_per_sequence`` random frames each, seeded)."""
    rng = np.random.default_rng(seed)
    parts = []
    for g, (sd, gd) in enumerate(zip(seq_dirs, gt_dirs, strict=True)):
        sd, gd = Path(sd), Path(gd)
        cams = seqio.read_cameras(gd / seqio.CAMERAS)
        files = seqio.list_frames(sd / seqio.RGB_DIR)
        n = len(cams["R"])
        if len(files) != n:
            raise ValueError(f"{sd}: {len(files)} frames but {n} ground-truth cameras in {gd}")
        pick = np.sort(rng.choice(n, min(frames_per_sequence, n), replace=False))
        with np.load(gd / seqio.FRAMES) as fz:
            depth, mask = fz["depth"][pick], fz["mask"][pick]
        parts.append(dict(
            images=np.stack([seqio.read_rgb(files[i]) for i in pick]), K=cams["K"][pick],
            R=cams["R"][pick], T=cams["T"][pick], depth=depth.astype(np.float32), masks=mask,
            cloud=_read_points(gd / seqio.POINTS), n=len(pick), group=g))
    if not parts:
        raise ValueError("no held-out sequences: set n_heldout_sequences > 0 in the config")
    cat = {k: np.concatenate([p[k] for p in parts]) for k in ("images", "K", "R", "T", "depth", "masks")}
    n = len(cat["images"])
    return TestSet(
        name="heldout-sequences", fit=np.ones(n, bool), test=np.ones(n, bool),
        instance=np.concatenate([np.full(p["n"], i) for i, p in enumerate(parts)]),
        clouds=[p["cloud"] for p in parts],
        group=np.concatenate([np.full(p["n"], p["group"]) for p in parts]), **cat)


def as_training_views(ts: TestSet, views: dict, height: int, width: int) -> TestSet:
    """``ts`` as the network saw its training frames: held-out sequences cut to their objects when the
    checkpoint trained on object crops (``views``: its ``ck["input"]``); single images are crops already.
    """
    if views.get("object_crop") and ts.name == "heldout-sequences":
        return crop_to_objects(ts, views["crop_margin"], height, width)
    return ts


def crop_to_objects(ts: TestSet, margin: float, height: int, width: int) -> TestSet:
    """The test set cut to its objects the way object-centred training views are
    (:func:`vpdr.data.crops.crop_frame`): each image's mask box enlarged by ``margin``, widened to the
    network's aspect ``height / width``, no jitter, resized to ``(height, width)``; K follows, poses
    do not change. Masks and depth are cut by nearest neighbour (0 / False outside the image). As
    in the single-image protocol the object's box is given (here: the mask's); an image without
    object pixels is used whole.
    """
    from vpdr.data.crops import crop_frame, expand_box, mask_box, whole_image_box

    out = {"images": [], "K": [], "masks": [], "depth": []}
    for i in range(len(ts)):
        m = ts.masks[i] if ts.masks is not None else np.ones(ts.images.shape[1:3], bool)
        box = mask_box(m) if m.any() else whole_image_box(m.shape)
        c = crop_frame(ts.images[i], ts.K[i], expand_box(box, margin if m.any() else 1.0, height / width),
                       (height, width), depth=None if ts.depth is None else ts.depth[i], mask=m)
        out["images"].append(c["image"])
        out["K"].append(c["K"])
        out["masks"].append(c["mask"])
        if ts.depth is not None:
            out["depth"].append(c["depth"])
    return dataclasses.replace(ts, images=np.stack(out["images"]), K=np.stack(out["K"]),
                               masks=np.stack(out["masks"]),
                               depth=np.stack(out["depth"]) if ts.depth is not None else None)
