"""Oracle stores: a synthetic sequence's ground truth written in the reconstruction store schema.

A real reconstruction fixes its own per-sequence gauge: COLMAP an arbitrary rigid frame and
scale, RGBD tracking an arbitrary rigid frame in metres. The oracle mimics that: with one
seeded random rigid ``h = (R_h, t_h)`` and (RGB only) a scale ``lambda``, store coordinates
``y`` relate to canonical ones by ``x = R_h (y / lambda) + t_h``, so every pose becomes

    R' = R R_h,    T' = lambda (R t_h + T),    D' = lambda D.

``quality["oracle_gauge"]`` holds ``R_h``, ``t_h`` and ``lambda`` so that tests (and oracle
experiments) can undo it: ``R = R' R_h^T``, ``T = T' / lambda - R t_h``.
"""

from __future__ import annotations

import logging
import zlib
from pathlib import Path

import numpy as np

from vpdr.geometry.rotation import random_rotation
from vpdr.io import sequence as seqio
from vpdr.io.store import SequenceData, write_store

log = logging.getLogger(__name__)

MODALITIES = ("rgb", "rgbd")


def oracle_gauge(
    category: str,
    sequence: str,
    modality: str,
    seed: int,
    scale_range: tuple[float, float] = (0.2, 5.0),
    translation_std: float = 2.0,
) -> dict:
    """The random gauge of one sequence's oracle store (deterministic in its arguments).

    Returns:
        dict ``R_h`` (3, 3), ``t_h`` (3,) metres, ``lambda`` (log-uniform in ``scale_range`` for
        ``rgb``, 1 for ``rgbd``).
    """
    if modality not in MODALITIES:
        raise ValueError(f"modality: expected one of {MODALITIES}, got {modality!r}")
    key = [int(seed), zlib.crc32(category.encode()), zlib.crc32(sequence.encode()), 7]
    rng = np.random.default_rng(np.random.SeedSequence(key))
    R_h = random_rotation(rng)
    t_h = rng.normal(0.0, translation_std, 3)
    lam = float(np.exp(rng.uniform(*np.log(scale_range)))) if modality == "rgb" else 1.0
    return {"R_h": R_h, "t_h": t_h, "lambda": lam}


def canonical_to_store(points: np.ndarray, gauge: dict) -> np.ndarray:
    """Canonical points (P, 3) in an oracle store's frame: ``y = lambda R_h^T (x - t_h)``.

    Args:
        points: (P, 3) canonical category frame (metres); gauge: ``quality["oracle_gauge"]``.

    Returns:
        (P, 3) store coordinates (SfM-like units for ``rgb``).
    """
    x = np.asarray(points, np.float64)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"canonical_to_store: expected points (P, 3), got {x.shape}")
    return gauge["lambda"] * (x - np.asarray(gauge["t_h"])) @ np.asarray(gauge["R_h"])  # row form


def write_oracle_store(
    seq_dir,
    gt_dir,
    store_path,
    category: str,
    sequence: str,
    modality: str,
    seed: int,
    scale_range: tuple[float, float] = (0.2, 5.0),
    translation_std: float = 2.0,
) -> Path:
    """Write the ground truth of one sequence as a vpdr.io store in a random gauge.

    Args:
        seq_dir: the sequence folder (``rgb/``, ``intrinsics.json``); images come from ``rgb/``.
        gt_dir: its ground-truth folder (``cameras.npz``, ``frames.npz``).
        store_path: the ``.zarr`` store to write (replaced atomically).
        category, sequence: names recorded in the store.
        modality: ``rgb`` (units ``sfm-units``, random scale) or ``rgbd`` (``metres``).
        seed: global seed (the gauge also depends on category and sequence).
        scale_range: range of the log-uniform ``lambda`` (rgb only).
        translation_std: std of ``t_h`` in metres.

    Returns:
        The store path. D is the clean GT z-depth in the gauge's units (0 = no surface),
        D_conf = 1 on valid pixels, masks = object masks, source ``ground-truth``.
    """
    seq_dir, gt_dir = Path(seq_dir), Path(gt_dir)
    g = oracle_gauge(category, sequence, modality, seed, scale_range, translation_std)
    R_h, t_h, lam = g["R_h"], g["t_h"], g["lambda"]
    cams = seqio.read_cameras(gt_dir / seqio.CAMERAS)
    frames = seqio.read_gt_frames(gt_dir / seqio.FRAMES)
    intr = seqio.read_intrinsics(seq_dir / seqio.INTRINSICS)
    files = seqio.list_frames(seq_dir / seqio.RGB_DIR)
    ids = cams["frame_ids"]
    if len(files) != len(ids) or len(frames["depth"]) != len(ids):
        raise ValueError(
            f"{seq_dir}: {len(files)} rgb frames, {len(frames['depth'])} GT depth maps and "
            f"{len(ids)} GT cameras; expected equal counts"
        )
    if not np.allclose(cams["K"], intr["K"]):
        raise ValueError(f"{seq_dir}: intrinsics.json disagrees with {gt_dir / seqio.CAMERAS}")
    images = np.stack([seqio.read_rgb(files[i]) for i in ids])
    R, T = cams["R"], cams["T"]
    R2 = R @ R_h
    T2 = lam * ((R @ t_h[:, None])[..., 0] + T)
    D = (frames["depth"] * lam).astype(np.float32)
    data = SequenceData(
        K=cams["K"],
        R=R2,
        T=T2,
        D=D,
        D_conf=(D > 0).astype(np.float32),
        images=images,
        frame_ids=ids.astype(np.int64),
        category=category,
        sequence=sequence,
        source="ground-truth",
        units="sfm-units" if modality == "rgb" else "metres",
        quality={
            "registered_fraction": 1.0,
            "modality": modality,
            "oracle_gauge": {
                "R_h": R_h.tolist(),
                "t_h": t_h.tolist(),
                "lambda": lam,
                "definition": "canonical x = R_h (y / lambda) + t_h; R' = R R_h, T' = lambda (R t_h + T), "
                "D' = lambda D",
            },
        },
        masks=frames["mask"].astype(bool),
    )
    log.info("%s/%s: oracle store (%s, lambda %.3f), %d frames", category, sequence, modality, lam, len(ids))
    return write_store(store_path, data)


def render_oracle_sequence(root, category: str, index: int, cfg, seed: int = 0) -> tuple[Path, Path]:
    """Render one synthetic sequence and write its oracle store and its GT cloud in the store's frame.

    For tests and oracle experiments: ``root/<category>/{sequences,ground_truth}/seqNNN``,
    ``root/stores/<category>/seqNNN.zarr`` and ``root/clouds/<category>/seqNNN.gt.ply`` (the
    instance's surface samples moved by :func:`canonical_to_store`).

    Args:
        root: output folder; category: "car" | "chair" (RGB | RGBD gauge); index: sequence index;
        cfg: a :class:`vpdr.synth.SynthConfig`; seed: generator and gauge seed.

    Returns:
        (store path, GT cloud path).
    """
    import open3d as o3d

    from vpdr.io import open_store
    from vpdr.synth.generate import generate_sequence

    root = Path(root)
    name = f"seq{index:03d}"
    seq, gt = root / category / "sequences" / name, root / category / "ground_truth" / name
    generate_sequence(category, index, seq, gt, cfg, seed=seed)
    store = write_oracle_store(seq, gt, root / "stores" / category / f"{name}.zarr", category=category,
                               sequence=name, modality="rgb" if category == "car" else "rgbd", seed=seed)
    x = np.asarray(o3d.io.read_point_cloud(str(gt / seqio.POINTS)).points)
    y = canonical_to_store(x, open_store(store).attrs["quality"]["oracle_gauge"])
    cloud = root / "clouds" / category / f"{name}.gt.ply"
    cloud.parent.mkdir(parents=True, exist_ok=True)
    o3d.io.write_point_cloud(str(cloud), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(y)))
    return store, cloud
