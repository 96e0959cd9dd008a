"""Detect a capture's folder layout and convert it into the project's sequence layout.

Layouts (:data:`LAYOUTS`):

- ``project``: the project's own layout (``rgb/`` and/or ``video.mp4``, optional ``depth/`` and
  ``intrinsics.json``, see :mod:`vpdr.io.sequence`); Redwood / LDOS RGBD captures (``rgb/``,
  ``depth/``) are this layout. Validated, and renumbered when the frames are not ``000000.png...``.
- ``image_folder``: png/jpg frames directly in the folder (sorted by name = temporal order), with an
  optional ``intrinsics.json`` (``"model": "OPENCV"`` adds k1, k2, p1, p2).
- ``7scenes``: 7-Scenes / tsdf-fusion (``frame-NNNNNN.color.jpg``, ``.depth.png``, ``.pose.txt``
  camera-to-world, ``camera-intrinsics.txt`` 3x3).
- ``middlebury``: Middlebury multi-view (images + ``*_par.txt``, ``P = K [R | t]``).
- ``nerfstudio``: a ``transforms.json`` (nerfstudio / instant-ngp) next to or above the images.
- ``co3d``: a CO3D / CO3Dv2 sequence folder (``images/frame000001.jpg``...) whose category folder
  (the parent) holds ``frame_annotations.jgz`` (:func:`vpdr.testsets.co3d_sequence_cameras`:
  PyTorch3D NDC cameras). Colour only: CO3D's depth maps are COLMAP's, in the sequence's units.

Reference poses, when a capture has them, go to a separate ground-truth folder
(``cameras.npz``, :func:`vpdr.io.sequence.write_cameras`) for evaluation only; ``frame_ids`` there
are the frame numbers of the ingested sequence (0..N-1).
"""

from __future__ import annotations

import logging
import shutil
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from vpdr.ingest import formats
from vpdr.io import sequence as seqio
from vpdr.testsets.co3d import FRAME_ANNOTATIONS, co3d_sequence_cameras

log = logging.getLogger(__name__)

LAYOUTS = ("project", "image_folder", "7scenes", "middlebury", "nerfstudio", "co3d")
IMAGE_EXT = (".png", ".jpg", ".jpeg")
CO3D_IMAGES = "images"


@dataclass
class IngestConfig:
    """Options of :func:`ingest_sequence`."""

    # Depth PNG units per metre (1000: millimetres as in 7-Scenes/Redwood; TUM RGB-D uses 5000).
    depth_scale: float = 1000.0
    # Depth values at or above this raw value are invalid (7-Scenes marks holes with 65535).
    depth_invalid_at: int = 65535
    # The median valid depth must lie in this range (metres), else the units are wrong.
    plausible_median_depth: tuple[float, float] = (0.1, 20.0)
    # Reference poses are read whenever present; False skips them.
    read_ground_truth: bool = True


def _images(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_EXT)


def detect_layout(folder) -> str:
    """Which of :data:`LAYOUTS` a capture folder is in.

    Raises:
        ValueError naming the folder and what each layout needs, when none fits.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"{folder}: not a folder (point data.root at a folder of sequence folders)")
    if formats.seven_scenes_frames(folder):
        return "7scenes"
    if (folder / formats.TRANSFORMS).is_file():
        return "nerfstudio"
    if list(folder.glob("*_par.txt")):
        return "middlebury"
    if (folder / CO3D_IMAGES).is_dir() and (folder.parent / FRAME_ANNOTATIONS).is_file():
        return "co3d"
    if (folder / seqio.RGB_DIR).is_dir() or (folder / seqio.VIDEO).is_file():
        return "project"
    if _images(folder):
        return "image_folder"
    raise ValueError(
        f"{folder}: unknown capture layout. Expected one of: rgb/ (+ depth/, intrinsics.json) or video.mp4 "
        "(project / Redwood layout); png/jpg frames in the folder (+ intrinsics.json); "
        "frame-NNNNNN.color.jpg + camera-intrinsics.txt (7-Scenes); images + *_par.txt (Middlebury); "
        "transforms.json (nerfstudio / instant-ngp); images/ + ../frame_annotations.jgz (CO3D)"
    )


def _reset(dst: Path) -> None:
    for sub in (seqio.RGB_DIR, seqio.DEPTH_DIR):
        if (dst / sub).exists():
            shutil.rmtree(dst / sub)
    dst.mkdir(parents=True, exist_ok=True)


def _copy_rgb(files: list[Path], dst: Path) -> tuple[int, int]:
    """Write frames as dst/rgb/000000.png...; return the (H, W) of the frames (all equal)."""
    out = dst / seqio.RGB_DIR
    out.mkdir(parents=True, exist_ok=True)
    hw = None
    for i, f in enumerate(files):
        img = seqio.read_rgb(f)
        if hw is None:
            hw = img.shape[:2]
        elif img.shape[:2] != hw:
            raise ValueError(
                f"{f}: size {img.shape[1]}x{img.shape[0]} differs from the first frame's "
                f"{hw[1]}x{hw[0]}; all frames of a sequence must have one size"
            )
        target = out / seqio.frame_name(i)
        if f.suffix.lower() == ".png":
            shutil.copyfile(f, target)  # already lossless: no re-encode
        else:
            seqio.write_rgb(target, img)
    return hw


def _copy_depth(files: list[Path], dst: Path, cfg: IngestConfig, rgb_hw) -> None:
    out = dst / seqio.DEPTH_DIR
    out.mkdir(parents=True, exist_ok=True)
    medians = []
    for i, f in enumerate(files):
        raw = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
        if raw is None:
            raise ValueError(f"{f}: unreadable depth image")
        if raw.ndim != 2 or raw.dtype != np.uint16:
            raise ValueError(
                f"{f}: depth must be a single-channel 16-bit PNG, got {raw.dtype} {raw.shape} "
                "(an 8-bit or colour image is a visualisation, not depth)"
            )
        if rgb_hw is not None and raw.shape != tuple(rgb_hw):
            log.info(
                "%s: depth %s differs from colour %s; it is resized at reconstruction", f, raw.shape, rgb_hw
            )
        raw = raw.copy()
        raw[raw >= cfg.depth_invalid_at] = 0
        metres = raw.astype(np.float64) / cfg.depth_scale
        if i % 10 == 0 and (metres > 0).any():
            medians.append(float(np.median(metres[metres > 0])))
        if cfg.depth_scale == 1000.0:
            cv2.imwrite(str(out / seqio.frame_name(i)), raw)
        else:
            seqio.write_depth_png(out / seqio.frame_name(i), metres)
    if not medians:
        raise ValueError(f"{files[0].parent}: every depth image is empty (all zeros)")
    med = float(np.median(medians))
    lo, hi = cfg.plausible_median_depth
    if not lo <= med <= hi:
        raise ValueError(
            f"{files[0].parent}: median depth {med:.3g} m with depth_scale {cfg.depth_scale:g} units per "
            f"metre is outside {lo}-{hi} m: depth in the wrong units? Set --depth-scale (1000 for "
            "millimetres, 5000 for TUM RGB-D, 1 for metres)"
        )


def _write_gt(gt_dir, K, R, T) -> None:
    gt_dir = Path(gt_dir)
    gt_dir.mkdir(parents=True, exist_ok=True)
    seqio.write_cameras(gt_dir / seqio.CAMERAS, K, R, T, np.arange(len(R)))


def _write_K(dst: Path, K, hw, distortion=None) -> None:
    dist = distortion if distortion and any(abs(v) > 0 for v in distortion.values()) else None
    seqio.write_intrinsics(dst / seqio.INTRINSICS, K, hw[1], hw[0], distortion=dist)


def ingest_sequence(
    src, dst_seq_dir, ground_truth_dir=None, layout: str | None = None, cfg: IngestConfig | None = None
) -> dict:
    """Convert one capture into the project's sequence layout.

    Args:
        src: the capture folder (for ``nerfstudio``, the folder of ``transforms.json``).
        dst_seq_dir: the sequence folder to write (``rgb/000000.png...``, ``depth/``,
            ``intrinsics.json``); may equal ``src`` for the ``project`` layout (validate only).
        ground_truth_dir: where reference poses go (``cameras.npz``) when the capture has them;
            None: not written.
        layout: one of :data:`LAYOUTS`, or None to detect it.
        cfg: options.

    Returns:
        dict: ``layout``, ``n_frames``, ``has_depth``, ``has_intrinsics``, ``model`` (PINHOLE/OPENCV or
        None), ``ground_truth`` (path of cameras.npz or None).

    Raises:
        ValueError naming the file and the fix for malformed inputs.
    """
    cfg = cfg or IngestConfig()
    src, dst = Path(src), Path(dst_seq_dir)
    layout = layout or detect_layout(src)
    if layout not in LAYOUTS:
        raise ValueError(f"layout: expected one of {LAYOUTS}, got {layout!r}")
    gt = None
    same = dst.resolve() == src.resolve()
    if same and layout != "project":
        raise ValueError(f"{dst}: the destination must differ from the source for layout {layout!r}")

    if layout == "project":
        rgb = _images(src / seqio.RGB_DIR) if (src / seqio.RGB_DIR).is_dir() else []
        depth = _images(src / seqio.DEPTH_DIR) if (src / seqio.DEPTH_DIR).is_dir() else []
        intr = seqio.read_intrinsics(src / seqio.INTRINSICS) if (src / seqio.INTRINSICS).exists() else None
        if depth and len(depth) != len(rgb):
            raise ValueError(
                f"{src}: {len(rgb)} frames in rgb/ but {len(depth)} in depth/; each colour frame "
                "needs its depth frame (same sorted order)"
            )
        if depth and intr is None:
            raise ValueError(
                f"{src / seqio.INTRINSICS}: RGBD sequences need their intrinsics; write "
                "{width, height, fx, fy, cx, cy} of the colour camera"
            )
        if not rgb and not (src / seqio.VIDEO).is_file():
            raise ValueError(f"{src}: rgb/ holds no png/jpg frames and there is no {seqio.VIDEO}")
        numbered = all(f.name == seqio.frame_name(i) for i, f in enumerate(rgb)) and all(
            f.name == seqio.frame_name(i) for i, f in enumerate(depth)
        )
        if same:
            if not numbered:
                raise ValueError(
                    f"{src}: frames must be named 000000.png, 000001.png, ... to be used in "
                    "place; ingest into another folder to renumber them"
                )
        else:
            _reset(dst)
            hw = _copy_rgb(rgb, dst) if rgb else None
            if (src / seqio.VIDEO).is_file():
                shutil.copyfile(src / seqio.VIDEO, dst / seqio.VIDEO)
            if depth:
                _copy_depth(depth, dst, cfg, hw)
            if intr is not None:
                shutil.copyfile(src / seqio.INTRINSICS, dst / seqio.INTRINSICS)
        n = len(rgb)
    elif layout == "image_folder":
        files = _images(src)
        if len(files) < 2:
            raise ValueError(f"{src}: {len(files)} image(s); a sequence needs at least 2 frames")
        intr = seqio.read_intrinsics(src / seqio.INTRINSICS) if (src / seqio.INTRINSICS).exists() else None
        _reset(dst)
        _copy_rgb(files, dst)
        if intr is not None:
            shutil.copyfile(src / seqio.INTRINSICS, dst / seqio.INTRINSICS)
        n = len(files)
    elif layout == "7scenes":
        frames = formats.seven_scenes_frames(src)
        colour = [p for _, p in frames]
        depth = []
        for num, p in frames:
            d = src / f"frame-{num:06d}.depth.png"
            if not d.exists():
                raise ValueError(
                    f"{d}: missing depth frame of {p.name} (7-Scenes needs frame-NNNNNN.depth.png "
                    "for every colour frame)"
                )
            depth.append(d)
        K = formats.read_matrix_txt(src / formats.SEVEN_SCENES_INTRINSICS, (3, 3))
        _reset(dst)
        hw = _copy_rgb(colour, dst)
        _copy_depth(depth, dst, cfg, hw)
        _write_K(dst, K, hw)
        intr = seqio.read_intrinsics(dst / seqio.INTRINSICS)
        has_poses = any((src / f"frame-{num:06d}.pose.txt").exists() for num, _ in frames)
        if cfg.read_ground_truth and has_poses and ground_truth_dir is not None:
            g = formats.read_7scenes_poses(src)
            _write_gt(ground_truth_dir, g["K"], g["R"], g["T"])
            gt = Path(ground_truth_dir) / seqio.CAMERAS
        n = len(colour)
    elif layout == "middlebury":
        pars = sorted(src.glob("*_par.txt"))
        if len(pars) != 1:
            raise ValueError(
                f"{src}: found {len(pars)} *_par.txt files; keep exactly one per sequence folder"
            )
        g = formats.read_middlebury_par(pars[0])
        files = [src / nm for nm in g["names"]]
        for f in files:
            if not f.exists():
                raise ValueError(f"{pars[0]}: lists {f.name}, which is not in {src}")
        if np.abs(g["K"] - g["K"][0]).max() > 1e-6:
            raise ValueError(
                f"{pars[0]}: the images have different intrinsics; the pipeline needs one camera per sequence"
            )
        _reset(dst)
        hw = _copy_rgb(files, dst)
        _write_K(dst, g["K"][0], hw)
        intr = seqio.read_intrinsics(dst / seqio.INTRINSICS)
        if cfg.read_ground_truth and ground_truth_dir is not None:
            _write_gt(ground_truth_dir, g["K"], g["R"], g["T"])
            gt = Path(ground_truth_dir) / seqio.CAMERAS
        n = len(files)
    elif layout == "co3d":
        g = co3d_sequence_cameras(src)
        files = g["names"]
        for f in files:
            if not f.exists():
                raise ValueError(f"{src.parent / FRAME_ANNOTATIONS}: lists {f}, which does not exist")
        _reset(dst)
        hw = _copy_rgb(files, dst)
        if tuple(g["sizes"][0]) != tuple(hw):
            raise ValueError(f"{src.parent / FRAME_ANNOTATIONS}: image.size {g['sizes'][0]} (H, W) but "
                             f"{files[0]} is {hw[0]}x{hw[1]}; fix the annotation (or the images)")
        spread = np.abs(g["K"] - g["K"][0]).max() / g["K"][0, 0, 0]
        if spread < 1e-6:
            _write_K(dst, g["K"][0], hw)
            intr = seqio.read_intrinsics(dst / seqio.INTRINSICS)
        else:  # one camera per sequence is what COLMAP gets: let it estimate it
            log.warning("%s: the frames' intrinsics differ (up to %.2g of the focal length); no intrinsics.json "
                        "written, COLMAP estimates them", src, spread)
            intr = None
        if cfg.read_ground_truth and ground_truth_dir is not None:
            _write_gt(ground_truth_dir, g["K"], g["R"], g["T"])
            gt = Path(ground_truth_dir) / seqio.CAMERAS
        n = len(files)
    else:  # nerfstudio
        g = formats.read_transforms_json(src / formats.TRANSFORMS)
        files = [src / nm for nm in g["names"]]
        for f in files:
            if not f.exists():
                raise ValueError(f"{src / formats.TRANSFORMS}: file_path {f.relative_to(src)} does not exist")
        if np.abs(g["K"] - g["K"][0]).max() > 1e-6:
            raise ValueError(
                f"{src / formats.TRANSFORMS}: frames have different intrinsics; the pipeline "
                "needs one camera per sequence"
            )
        _reset(dst)
        hw = _copy_rgb(files, dst)
        if hw != (g["height"], g["width"]):
            raise ValueError(
                f"{src / formats.TRANSFORMS}: w, h = {g['width']}x{g['height']} but the images are "
                f"{hw[1]}x{hw[0]}; fix w/h (or the images)"
            )
        _write_K(dst, g["K"][0], hw, g["distortion"])
        intr = seqio.read_intrinsics(dst / seqio.INTRINSICS)
        if cfg.read_ground_truth and ground_truth_dir is not None:
            _write_gt(ground_truth_dir, g["K"], g["R"], g["T"])
            gt = Path(ground_truth_dir) / seqio.CAMERAS
        n = len(files)

    has_depth = (dst / seqio.DEPTH_DIR).is_dir() and any((dst / seqio.DEPTH_DIR).iterdir())
    summary = {
        "layout": layout,
        "n_frames": int(n),
        "has_depth": bool(has_depth),
        "has_intrinsics": intr is not None,
        "model": intr["model"] if intr else None,
        "ground_truth": str(gt) if gt else None,
    }
    log.info(
        "ingested %s (%s): %d frames, depth %s, intrinsics %s, reference poses %s",
        src,
        layout,
        n,
        has_depth,
        summary["model"],
        gt,
    )
    return summary
