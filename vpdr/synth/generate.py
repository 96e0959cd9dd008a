"""Synthetic walk-around and turntable sequences with full ground truth (the FreiburgCars / LDOS stand-in).

Writes the input sequence folder and, apart from it, the ground-truth folder, in the layout of
:mod:`vpdr.io.sequence` (users' real captures use the same input layout).
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import shutil
import sys
import zlib
from pathlib import Path

import cv2
import numpy as np
import open3d as o3d
from tqdm import tqdm

from vpdr.geometry.camera import intrinsics_matrix
from vpdr.io import sequence as seqio
from vpdr.synth.config import SynthConfig
from vpdr.synth.path import turntable, walkaround
from vpdr.synth.scene import build_scene
from vpdr.synth.sensor import sensor_depth
from vpdr.synth.shapes import CATEGORIES, Instance, make_instance, sample_surface_points

log = logging.getLogger(__name__)

CANONICAL_FRAME = (
    "x forward, y left, z up; origin at the base centre (bounding-box centre in x, y; "
    "floor contact z = 0); metres"
)
_SPLITS = {"train": 0, "test": 1, "test_view": 2, "validation_view": 3}
_STREAMS = {"shape": 0, "scene": 1, "path": 2, "render": 3, "depth": 4, "points": 5, "view": 6}


def check_category(category: str) -> None:
    if category not in CATEGORIES:
        raise ValueError(f"category: expected one of {CATEGORIES}, got {category!r}")


def make_rng(seed: int, category: str, split: str, index: int, stream: str) -> np.random.Generator:
    """Independent generator per (seed, category, split, index, stream).

    Streams are separate so that, e.g., changing the image size does not change the instance's
    shape, and training instances (split ``train``) never coincide with test ones (``test``).
    """
    key = [int(seed), zlib.crc32(category.encode()), _SPLITS[split], int(index), _STREAMS[stream]]
    return np.random.default_rng(np.random.SeedSequence(key))


def make_instance_for(category: str, split: str, index: int, seed: int, shape_ranges: dict | None = None) -> Instance:
    """The ``index``-th instance of ``category`` in ``split`` (``train`` or ``test``); ``shape_ranges``:
    ``synth.shape_ranges`` (:func:`vpdr.synth.shapes.shape_ranges`)."""
    check_category(category)
    return make_instance(category, make_rng(seed, category, split, index, "shape"), shape_ranges)


def intrinsics_from_fov(width: int, height: int, fov_deg: float) -> np.ndarray:
    """(3, 3) square-pixel K with horizontal field of view ``fov_deg`` and a centred principal
    point ((W - 1) / 2, (H - 1) / 2 in OpenCV pixel centres)."""
    f = width / 2.0 / np.tan(np.deg2rad(fov_deg) / 2.0)
    return intrinsics_matrix(f, f, (width - 1) / 2.0, (height - 1) / 2.0)


@contextlib.contextmanager
def atomic_dir(path):
    """Yield a temporary sibling folder; on success it replaces ``path`` (a killed writer leaves
    only the hidden temporary folder, never a folder that looks finished)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if path.exists():
        shutil.rmtree(path)  # os.replace cannot replace a non-empty directory
    os.replace(tmp, path)


def write_instance_geometry(inst: Instance, folder: Path, n_points: int, rng: np.random.Generator) -> None:
    """Write ``mesh.ply`` (merged instance mesh) and ``points.ply`` (dense outer-surface samples
    with normals), canonical frame, metres, binary PLY."""
    if not o3d.io.write_triangle_mesh(str(folder / seqio.MESH), inst.legacy_mesh(), write_ascii=False):
        raise OSError(f"{folder / seqio.MESH}: could not write mesh")
    pts, nrm = sample_surface_points(inst, n_points, rng)
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    pc.normals = o3d.utility.Vector3dVector(nrm)
    if not o3d.io.write_point_cloud(str(folder / seqio.POINTS), pc, write_ascii=False):
        raise OSError(f"{folder / seqio.POINTS}: could not write points")


def instance_meta(inst: Instance) -> dict:
    lo, hi = inst.bbox
    return {
        "category": inst.category,
        "shape_params": inst.params,
        "texture_seed": inst.texture_seed,
        "object_size": inst.size,
        "object_size_definition": "bounding-box diagonal (m)",
        "bbox_min": lo.tolist(),
        "bbox_max": hi.tolist(),
        "canonical_frame": CANONICAL_FRAME,
        "units": "metres",
    }


def write_video(path: Path, frames: list[np.ndarray], fps: float) -> int:
    """Write RGB frames as mp4v and return the frame count OpenCV reads back (must equal len)."""
    H, W = frames[0].shape[:2]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (W, H))
    if not vw.isOpened():
        raise OSError(f"{path}: OpenCV could not open an mp4v writer")
    for f in frames:
        vw.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    vw.release()
    cap = cv2.VideoCapture(str(path))
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    if n != len(frames):
        raise RuntimeError(f"{path}: wrote {len(frames)} frames but OpenCV reads back {n}")
    return n


def generate_sequence(category: str, index: int, seq_dir, gt_dir, cfg: SynthConfig, seed: int) -> dict:
    """Render one sequence of a new instance and write inputs and ground truth.

    Inputs (``seq_dir``): ``video.mp4``, ``rgb/%06d.png``, ``depth/%06d.png`` (uint16 mm, sensor
    noise and holes), ``intrinsics.json``. Ground truth (``gt_dir``): ``cameras.npz`` (K, R, T
    world-to-camera in the canonical frame, metres), ``frames.npz`` (clean z-depth, object mask),
    ``mesh.ply``, ``points.ply``, ``meta.json``. Both folders are replaced atomically.

    ``cfg.capture`` picks the capture: ``walkaround`` (a hand-held camera circles the static object,
    :func:`~vpdr.synth.path.walkaround`) or ``turntable`` (a fixed camera, the object turning about
    the vertical axis through its centre, :func:`~vpdr.synth.path.turntable`). Either way the
    cameras are relative to the object's canonical frame (what SfM on object-only masks recovers);
    for a turntable ``meta.json``'s ``turntable`` entry also holds the turn angles and the fixed
    camera in the room (the canonical frame of frame 0), from which the static room-relative poses
    follow.

    Args:
        category: ``car`` or ``chair``.
        index: instance / sequence number within the category (0, 1, ...).
        cfg: generator settings.
        seed: global seed; outputs are a deterministic function of (seed, category, index, cfg).

    Returns:
        The meta dict written to ``meta.json``.
    """
    check_category(category)
    cfg.validate()
    inst = make_instance_for(category, "train", index, seed, cfg.shape_ranges)
    capture = walkaround if cfg.capture == "walkaround" else turntable
    path = capture(make_rng(seed, category, "train", index, "path"), cfg, inst.centre, inst.size)
    moving = cfg.capture == "turntable"  # the object moves, the camera stays
    scene = build_scene(
        inst,
        cfg,
        make_rng(seed, category, "train", index, "scene"),
        path["radius_mean"],
        float(path["eye"][:, 2].max()),
    )
    H, W, N = cfg.height, cfg.width, path["n_frames"]
    K = intrinsics_from_fov(W, H, cfg.fov_deg)
    rng_render = make_rng(seed, category, "train", index, "render")
    rng_depth = make_rng(seed, category, "train", index, "depth")
    seq_dir, gt_dir = Path(seq_dir), Path(gt_dir)
    log.info(
        "%s %d (%s): %d frames %dx%d, size %.2f m, radius %.2f m",
        category,
        index,
        cfg.capture,
        N,
        W,
        H,
        inst.size,
        path["radius_mean"],
    )
    depth_gt = np.zeros((N, H, W), np.float32)
    mask_gt = np.zeros((N, H, W), bool)
    valid_frac = []
    with atomic_dir(seq_dir) as sdir, atomic_dir(gt_dir) as gdir:
        (sdir / seqio.RGB_DIR).mkdir()
        (sdir / seqio.DEPTH_DIR).mkdir()
        frames = []
        for i in tqdm(range(N), desc=f"{category} {index}", disable=not sys.stderr.isatty()):
            if moving:
                scene.set_object_pose(path["object_R"][i], path["object_t"][i])
                out = scene.render(K, path["room_R"], path["room_T"], H, W, rng_render, cfg.rgb_noise_std)
            else:
                out = scene.render(K, path["R"][i], path["T"][i], H, W, rng_render, cfg.rgb_noise_std)
            noisy = sensor_depth(out["depth"], out["cos_incidence"], rng_depth, cfg)
            seqio.write_rgb(sdir / seqio.RGB_DIR / seqio.frame_name(i), out["rgb"])
            seqio.write_depth_png(sdir / seqio.DEPTH_DIR / seqio.frame_name(i), noisy)
            frames.append(out["rgb"])
            depth_gt[i], mask_gt[i] = out["depth"], out["mask"]
            valid_frac.append(float((noisy > 0).mean()))
        write_video(sdir / seqio.VIDEO, frames, cfg.fps)
        seqio.write_intrinsics(sdir / seqio.INTRINSICS, K, W, H)
        seqio.write_cameras(
            gdir / seqio.CAMERAS, np.broadcast_to(K, (N, 3, 3)), path["R"], path["T"], np.arange(N)
        )
        seqio.write_gt_frames(gdir / seqio.FRAMES, depth_gt, mask_gt)
        write_instance_geometry(inst, gdir, cfg.gt_points, make_rng(seed, category, "train", index, "points"))
        meta = {
            **instance_meta(inst),
            "sequence": seq_dir.name,
            "index": int(index),
            "seed": int(seed),
            "n_frames": int(N),
            "capture": cfg.capture,
            "height": H,
            "width": W,
            "path": {
                k: path[k]
                for k in ("arc_deg", "start_azimuth_deg", "direction", "radius_mean", "elevation_mean_deg")
            },
            "path_radius": float(path["radius_mean"]),
            "scene": scene.info,
            "mask_fraction_mean": float(mask_gt.mean()),
            "depth_valid_fraction_mean": float(np.mean(valid_frac)),
            "config": _cfg_dict(cfg),
        }
        if moving:
            meta["turntable"] = {
                "turn_deg": path["turn_deg"].tolist(),
                "turn_direction": path["turn_direction"],
                "axis": "room z through the object's bounding-box centre",
                "centre": inst.centre.tolist(),
                "object_pose": "p_room = Rz(turn_deg) (p - centre) + centre, p canonical",
                "camera_R": path["room_R"].tolist(),
                "camera_T": path["room_T"].tolist(),
                "camera_centre": path["room_eye"].tolist(),
                "camera_pose": "room-to-camera p_cam = camera_R p_room + camera_T (OpenCV axes, metres); "
                "cameras.npz has R = camera_R Rz, T = camera_R (centre - Rz centre) + camera_T",
                "room_frame": "the canonical frame of frame 0 (turn_deg[0] = 0)",
            }
        (gdir / seqio.META).write_text(json.dumps(meta, indent=2) + "\n")
    return meta


def _cfg_dict(cfg: SynthConfig) -> dict:
    import dataclasses

    return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(cfg).items()}
