"""On-disk layout of one input sequence and of its ground truth.

An input sequence is a folder (users' real captures use the same layout)::

    <sequence>/
        video.mp4          RGB video (any OpenCV-readable container), and/or
        rgb/000000.png     RGB frames, lossless, numbered from 0
        depth/000000.png   optional depth, uint16 millimetres, 0 = no measurement
        intrinsics.json    {"width", "height", "fx", "fy", "cx", "cy", "model": "PINHOLE"}
                           (OpenCV pixel centres; "model": "OPENCV" adds "k1", "k2", "p1", "p2")

Ground truth, for evaluation only, is kept apart from the inputs::

    <ground_truth>/
        cameras.npz        K (N,3,3), R (N,3,3), T (N,3) world-to-camera in the canonical
                           category frame (metres), frame_ids (N,)
        frames.npz         depth (N,H,W) float32 metres (noise-free, 0 = background sky),
                           mask (N,H,W) bool object mask
        mesh.ply           the instance mesh (canonical frame, metres)
        points.ply         dense GT point cloud sampled on the mesh surface
        meta.json          generator parameters (shape parameters, seed, path radius, ...)
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from vpdr.geometry.camera import intrinsics_matrix

INTRINSICS = "intrinsics.json"
VIDEO = "video.mp4"
RGB_DIR = "rgb"
DEPTH_DIR = "depth"
CAMERAS = "cameras.npz"
FRAMES = "frames.npz"
MESH = "mesh.ply"
POINTS = "points.ply"
META = "meta.json"

DISTORTION_KEYS = ("k1", "k2", "p1", "p2")


def frame_name(i: int, ext: str = ".png") -> str:
    """File name of frame ``i``: ``000123.png``."""
    return f"{i:06d}{ext}"


def write_intrinsics(path, K: np.ndarray, width: int, height: int, distortion: dict | None = None) -> None:
    """Write ``intrinsics.json`` from a (3, 3) OpenCV-convention K."""
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3):
        raise ValueError(f"K: expected (3, 3), got {K.shape}")
    d = {
        "width": int(width),
        "height": int(height),
        "fx": float(K[0, 0]),
        "fy": float(K[1, 1]),
        "cx": float(K[0, 2]),
        "cy": float(K[1, 2]),
        "model": "PINHOLE",
    }
    if distortion:
        d["model"] = "OPENCV"
        d.update({k: float(distortion.get(k, 0.0)) for k in DISTORTION_KEYS})
    Path(path).write_text(json.dumps(d, indent=2) + "\n")


def read_intrinsics(path) -> dict:
    """Read ``intrinsics.json``.

    Returns:
        dict with ``K`` (3, 3) float64 (OpenCV pixel centres), ``width``, ``height``, ``model``
        and ``distortion`` (dict k1, k2, p1, p2; zeros for PINHOLE).

    Raises:
        ValueError naming the file and the missing or malformed key.
    """
    path = Path(path)
    try:
        d = json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(
            f"{path}: intrinsics file missing; write {{width, height, fx, fy, cx, cy}}") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from e
    for key in ("width", "height", "fx", "fy", "cx", "cy"):
        if key not in d:
            raise ValueError(f"{path}: missing key {key!r} (need width, height, fx, fy, cx, cy)")
        if not isinstance(d[key], (int, float)):
            raise ValueError(f"{path}: key {key!r} must be a number, got {d[key]!r}")
    model = d.get("model", "PINHOLE")
    if model not in ("PINHOLE", "OPENCV"):
        raise ValueError(f"{path}: model {model!r} not supported (PINHOLE or OPENCV)")
    return {
        "K": intrinsics_matrix(d["fx"], d["fy"], d["cx"], d["cy"]),
        "width": int(d["width"]),
        "height": int(d["height"]),
        "model": model,
        "distortion": {k: float(d.get(k, 0.0)) for k in DISTORTION_KEYS},
    }


def write_depth_png(path, depth_m: np.ndarray) -> None:
    """Write a depth map in metres as a uint16 millimetre PNG (0 = invalid).

    Args:
        depth_m: (H, W) float depth in metres; non-finite or <= 0 become 0.
    """
    d = np.nan_to_num(np.asarray(depth_m, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    mm = np.clip(np.round(d * 1000.0), 0, 65535).astype(np.uint16)
    if not cv2.imwrite(str(path), mm):
        raise OSError(f"{path}: could not write depth PNG")


def read_depth_png(path) -> np.ndarray:
    """Read a uint16 millimetre depth PNG as (H, W) float32 metres (0 = invalid)."""
    mm = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if mm is None:
        raise ValueError(f"{path}: unreadable depth image")
    if mm.dtype != np.uint16 or mm.ndim != 2:
        raise ValueError(
            f"{path}: depth must be a single-channel uint16 PNG in millimetres, got {mm.dtype} {mm.shape}"
        )
    return mm.astype(np.float32) / 1000.0


def write_rgb(path, image: np.ndarray) -> None:
    """Write an (H, W, 3) uint8 RGB image (PNG or JPEG by extension)."""
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"image: expected (H, W, 3) uint8, got {image.shape} {image.dtype}")
    if not cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):
        raise OSError(f"{path}: could not write image")


def read_rgb(path) -> np.ndarray:
    """Read an image file as (H, W, 3) uint8 RGB."""
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError(f"{path}: unreadable image (missing, truncated or not an image)")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def write_cameras(path, K: np.ndarray, R: np.ndarray, T: np.ndarray, frame_ids: np.ndarray) -> None:
    """Write GT cameras: K (N,3,3), R (N,3,3), T (N,3) world-to-camera, frame_ids (N,)."""
    n = len(R)
    for name, a, tail in (("K", K, (3, 3)), ("R", R, (3, 3)), ("T", T, (3,))):
        if np.shape(a) != (n, *tail):
            raise ValueError(f"{name}: expected {(n, *tail)}, got {np.shape(a)}")
    savez_deterministic(path, K=np.asarray(K, np.float64), R=np.asarray(R, np.float64),
                        T=np.asarray(T, np.float64), frame_ids=np.asarray(frame_ids, np.int64))


def read_cameras(path) -> dict:
    """Read GT cameras written by :func:`write_cameras`: dict of K, R, T, frame_ids."""
    with np.load(path) as z:
        return {k: z[k] for k in ("K", "R", "T", "frame_ids")}


def savez_deterministic(path, compress: bool = True, **arrays) -> None:
    """``np.savez(_compressed)`` with fixed zip timestamps, so equal arrays give equal bytes.

    (``np.savez`` stamps every member with the current time.) Readable with ``np.load``.
    """
    import zipfile

    from numpy.lib import format as npformat

    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with zipfile.ZipFile(path, mode="w", compression=method, allowZip64=True) as zf:
        for key, val in arrays.items():
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = method
            with zf.open(info, "w", force_zip64=True) as f:
                npformat.write_array(f, np.asanyarray(val), allow_pickle=False)


def write_gt_frames(path, depth: np.ndarray, mask: np.ndarray) -> None:
    """Write ``frames.npz``: depth (N,H,W) float32 metres (0 = no surface), mask (N,H,W) bool."""
    depth = np.asarray(depth, dtype=np.float32)
    mask = np.asarray(mask, dtype=bool)
    if depth.ndim != 3 or mask.shape != depth.shape:
        raise ValueError(f"depth, mask: expected equal (N, H, W) shapes, got {depth.shape}, {mask.shape}")
    savez_deterministic(path, depth=depth, mask=mask)


def read_gt_frames(path) -> dict:
    """Read ``frames.npz`` written by :func:`write_gt_frames`: dict of depth, mask."""
    with np.load(path) as z:
        return {"depth": z["depth"], "mask": z["mask"]}


def list_frames(folder) -> list[Path]:
    """Sorted image files (png/jpg) of a frame folder."""
    folder = Path(folder)
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in (".png", ".jpg", ".jpeg"))
