"""Frame extraction: a video file or an image folder to numbered working-resolution frames.

The source frames are split into windows of ``stride`` consecutive frames (the stride grows so
that at most ``max_frames`` windows remain); in each window the sharpest frame (variance of the
Laplacian) is kept, so motion-blurred frames are dropped instead of sampled evenly. Kept frames are
resized to the working resolution and written as ``out_dir/000000.png, 000001.png, ...``; the
intrinsics are scaled to match. A Parquet index records every source frame's number, sharpness
and whether it was kept.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from vpdr.geometry.camera import intrinsics_matrix, scale_intrinsics
from vpdr.io.sequence import DISTORTION_KEYS, frame_name, list_frames, read_rgb, write_intrinsics, write_rgb
from vpdr.log import progress

log = logging.getLogger(__name__)


@dataclass
class FramesConfig:
    """Options of :func:`extract_frames`."""

    # Frame budget: the stride grows until at most this many frames are kept (None: no budget).
    max_frames: int | None = 100
    # Keep one frame per `stride` source frames (at least; see max_frames).
    stride: int = 1
    # Working resolution in pixels. Both None: the source size; one None: keep the aspect ratio.
    height: int | None = None
    width: int | None = None
    # Keep the sharpest frame of each window (else the first one, i.e. even spacing).
    select_sharpest: bool = True
    # Candidates per window: the first `window` frames of each stride window (None: all of them).
    # A smaller window keeps the spacing more even at the cost of fewer candidates.
    window: int | None = None
    # A decoded frame count below this fraction of the container's frame count means a truncated
    # video (containers' counts can be estimates off by a frame or two).
    min_decoded_fraction: float = 0.98


def sharpness(image: np.ndarray) -> float:
    """Variance of the Laplacian of the grey image (higher = sharper).

    Args:
        image: (H, W, 3) uint8 RGB or (H, W) grey.
    """
    grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
    return float(cv2.Laplacian(grey, cv2.CV_64F, ksize=3).var())


def _working_size(src_hw: tuple[int, int], cfg: FramesConfig) -> tuple[int, int]:
    H, W = src_hw
    if cfg.height is None and cfg.width is None:
        return H, W
    if cfg.height is not None and cfg.width is not None:
        return int(cfg.height), int(cfg.width)
    if cfg.height is not None:
        return int(cfg.height), max(1, round(W * cfg.height / H))
    return max(1, round(H * cfg.width / W)), int(cfg.width)


def _iter_video(path: Path) -> Iterator[np.ndarray]:
    cap = cv2.VideoCapture(str(path))
    try:
        while True:
            ok, bgr = cap.read()
            if not ok:
                return
            yield cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    finally:
        cap.release()


def _open_source(source: Path) -> tuple[str, list[Path] | None, int | None]:
    """Check the source; return (kind, image files or None, container frame count or None)."""
    if source.is_dir():
        files = list_frames(source)
        if len(files) < 2:
            raise ValueError(f"{source}: {len(files)} image(s) in the folder; a sequence needs at least 2 "
                             "frames (png/jpg) -- point the config at the folder that holds the frames")
        return "folder", files, None
    if not source.is_file():
        raise ValueError(f"{source}: no such video file or image folder (check the sequence path)")
    cap = cv2.VideoCapture(str(source))
    opened = cap.isOpened()
    count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if opened else -1
    cap.release()
    if not opened:
        raise ValueError(f"{source}: OpenCV cannot open this video (unreadable, truncated or an unsupported "
                         "codec); re-encode it, e.g. `ffmpeg -i IN -c:v mjpeg -q:v 2 OUT.avi`, or extract "
                         "the frames into an image folder")
    return "video", None, count if count > 0 else None


def _frames(kind: str, source: Path, files: list[Path] | None) -> Iterator[np.ndarray]:
    if kind == "video":
        yield from _iter_video(source)
    else:
        for f in files:
            yield read_rgb(f)


def _resize(img: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    if img.shape[:2] == hw:
        return img
    # INTER_AREA when shrinking (no aliasing), linear when enlarging
    shrink = hw[0] * hw[1] < img.shape[0] * img.shape[1]
    return cv2.resize(img, (hw[1], hw[0]), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)


def _intrinsics_K(intrinsics: dict, src_hw: tuple[int, int]) -> tuple[np.ndarray, tuple[int, int]]:
    """K and the (H, W) it refers to, from read_intrinsics' dict or a plain {fx, fy, cx, cy} dict."""
    if "K" in intrinsics:
        K = np.asarray(intrinsics["K"], dtype=np.float64)
    else:
        try:
            K = intrinsics_matrix(intrinsics["fx"], intrinsics["fy"], intrinsics["cx"], intrinsics["cy"])
        except KeyError as e:
            raise ValueError(f"intrinsics: need 'K' or fx, fy, cx, cy; missing {e}") from None
    if K.shape != (3, 3):
        raise ValueError(f"intrinsics['K']: expected (3, 3), got {K.shape}")
    hw = (int(intrinsics.get("height", src_hw[0])), int(intrinsics.get("width", src_hw[1])))
    return K, hw


def undistortion(K: np.ndarray, distortion: dict | None, hw: tuple[int, int]):
    """OpenCV undistortion of frames of size ``hw`` = (H, W) with (k1, k2, p1, p2) ``distortion``.

    Returns:
        (maps, K_new): ``maps`` for ``cv2.remap`` (None when there is no distortion) and the
        (3, 3) pinhole K of the undistorted frames (alpha = 0: only valid pixels, no black border).
    """
    d = np.array([float((distortion or {}).get(k, 0.0)) for k in DISTORTION_KEYS])
    if not np.any(d):
        return None, np.asarray(K, np.float64)
    size = (int(hw[1]), int(hw[0]))
    K_new, _ = cv2.getOptimalNewCameraMatrix(K, d, size, 0.0, size)
    maps = cv2.initUndistortRectifyMap(K, d, None, K_new, size, cv2.CV_32FC1)
    return maps, K_new


def source_camera(intrinsics: dict | None, src_hw: tuple[int, int], source="the frames"):
    """The camera of source frames of size ``src_hw`` = (H, W): intrinsics scaled to that size, and
    the undistortion maps when the intrinsics carry OpenCV distortion.

    Returns:
        (maps or None, K (3, 3) of the frames after undistortion, or None without intrinsics).
        Colour frames are remapped with ``cv2.INTER_LINEAR``; depth maps registered to them with
        ``cv2.INTER_NEAREST`` (never blend depths across an edge).
    """
    if intrinsics is None:
        return None, None
    K, k_hw = _intrinsics_K(intrinsics, src_hw)
    if abs(k_hw[1] / k_hw[0] - src_hw[1] / src_hw[0]) > 0.01:
        raise ValueError(f"intrinsics: they describe a {k_hw[1]}x{k_hw[0]} image but {source} is "
                         f"{src_hw[1]}x{src_hw[0]} (another aspect ratio); fix width/height in "
                         "intrinsics.json")
    # distortion coefficients act on normalised coordinates: unchanged by the resize
    K_src = scale_intrinsics(K, src_hw[1] / k_hw[1], src_hw[0] / k_hw[0])
    if intrinsics.get("model", "PINHOLE") == "OPENCV":
        return undistortion(K_src, intrinsics.get("distortion"), src_hw)
    return None, K_src


def select_frames(sharp: np.ndarray, stride: int, window: int | None, select_sharpest: bool) -> np.ndarray:
    """Indices of the kept source frames: one per window of ``stride`` frames.

    Args:
        sharp: (n,) sharpness of every source frame.
        stride: window length; window: candidates at the start of each window (None: all).

    Returns:
        (ceil(n / stride),) int64 source indices, increasing.
    """
    n = len(sharp)
    w = stride if window is None else max(1, min(int(window), stride))
    keep = []
    for start in range(0, n, stride):
        cand = sharp[start:min(start + w, n)]
        keep.append(start + (int(np.argmax(cand)) if select_sharpest else 0))
    return np.asarray(keep, dtype=np.int64)


def extract_frames(source, out_dir, intrinsics: dict | None = None, cfg: FramesConfig | None = None,
                   index_path=None, intrinsics_path=None) -> pd.DataFrame:
    """Extract the working frames of one sequence.

    Args:
        source: a video file (any container OpenCV reads) or a folder of png/jpg frames (sorted by
            name = temporal order, all the same size).
        out_dir: folder that receives ``000000.png, 000001.png, ...`` (old png files there are
            removed first).
        intrinsics: the source camera, as returned by :func:`vpdr.io.sequence.read_intrinsics`
            (``K`` (3, 3) OpenCV convention, ``width``, ``height``, optional ``distortion``) or a
            dict of fx, fy, cx, cy (width/height default to the source size); None if unknown.
        cfg: options.
        index_path: Parquet frame index to write (default ``out_dir/../frames.parquet``).
        intrinsics_path: if given and ``intrinsics`` is known, write the scaled intrinsics there
            (``intrinsics.json`` format).

    With ``"model": "OPENCV"`` intrinsics the frames are undistorted (OpenCV, alpha = 0) before they
    are resized and written, and the written / returned K is the undistorted pinhole camera.

    Returns:
        DataFrame, one row per source frame: ``source_frame`` (int), ``sharpness`` (float),
        ``selected`` (bool), ``frame`` (output index, -1 when not kept). ``attrs`` holds
        ``width``, ``height`` (working size), ``source_width``, ``source_height``, ``stride`` and
        ``K`` (3x3 nested list, scaled intrinsics) when ``intrinsics`` was given.

    Raises:
        ValueError naming the file and the fix: unreadable or truncated video, a folder with fewer
        than 2 frames, frames of different sizes, bad intrinsics.
    """
    cfg = cfg or FramesConfig()
    if cfg.stride < 1:
        raise ValueError(f"FramesConfig.stride: expected >= 1, got {cfg.stride}")
    if cfg.max_frames is not None and cfg.max_frames < 2:
        raise ValueError(f"FramesConfig.max_frames: expected >= 2 or None, got {cfg.max_frames}")
    source, out_dir = Path(source), Path(out_dir)
    kind, files, count = _open_source(source)

    # pass 1: sharpness of every source frame at the working resolution
    sharp = []
    src_hw = work_hw = None
    for i, img in enumerate(progress(_frames(kind, source, files), desc=f"sharpness {source.name}")):
        if src_hw is None:
            src_hw = img.shape[:2]
            work_hw = _working_size(src_hw, cfg)
        elif img.shape[:2] != src_hw:
            where = files[i] if files else f"{source} frame {i}"
            raise ValueError(f"{where}: size {img.shape[1]}x{img.shape[0]} differs from the first frame's "
                             f"{src_hw[1]}x{src_hw[0]}; all frames of a sequence must have one size")
        sharp.append(sharpness(_resize(img, work_hw)))
    n = len(sharp)
    if kind == "video":
        if n < 2:
            raise ValueError(f"{source}: decoded {n} frame(s); a sequence needs at least 2 (the video is "
                             "empty or truncated: re-export it)")
        if count is not None and n < cfg.min_decoded_fraction * count - 1:
            raise ValueError(f"{source}: the container announces {count} frames but only {n} decode; the "
                             "file is truncated or corrupt (copy or re-export it completely)")
    sharp = np.asarray(sharp, dtype=np.float64)

    stride = cfg.stride
    if cfg.max_frames is not None:
        stride = max(stride, math.ceil(n / cfg.max_frames))
    keep = select_frames(sharp, stride, cfg.window, cfg.select_sharpest)
    out_index = np.full(n, -1, dtype=np.int64)
    out_index[keep] = np.arange(len(keep))

    # undistortion (intrinsics with OpenCV distortion): the stored frames are pinhole images
    maps, K_src = source_camera(intrinsics, src_hw, source)

    # pass 2: write the kept frames (decoding again keeps memory at one frame)
    out_dir.mkdir(parents=True, exist_ok=True)
    for old in out_dir.glob("*.png"):
        old.unlink()
    written = 0
    for i, img in enumerate(_frames(kind, source, files)):
        if out_index[i] >= 0:
            if maps is not None:
                img = cv2.remap(img, maps[0], maps[1], cv2.INTER_LINEAR)
            write_rgb(out_dir / frame_name(int(out_index[i])), _resize(img, work_hw))
            written += 1
    if written != len(keep):
        raise ValueError(f"{source}: decoded a different number of frames on the second pass ({written} of "
                         f"{len(keep)} kept frames); the file is unstable to read: re-export it")

    df = pd.DataFrame({
        "frame": out_index,
        "source_frame": np.arange(n, dtype=np.int64),
        "sharpness": sharp,
        "selected": out_index >= 0,
    })
    df.attrs.update({"width": int(work_hw[1]), "height": int(work_hw[0]), "source_width": int(src_hw[1]),
                     "source_height": int(src_hw[0]), "stride": int(stride), "source": str(source)})
    if intrinsics is not None:
        K_work = scale_intrinsics(K_src, work_hw[1] / src_hw[1], work_hw[0] / src_hw[0])
        df.attrs["K"] = K_work.tolist()
        df.attrs["undistorted"] = maps is not None
        if intrinsics_path is not None:
            # the written frames are undistorted: their camera is a plain pinhole
            write_intrinsics(intrinsics_path, K_work, work_hw[1], work_hw[0])
    index_path = Path(index_path) if index_path is not None else out_dir.parent / "frames.parquet"
    index_path.parent.mkdir(parents=True, exist_ok=True)
    df.to_parquet(index_path, index=False)
    log.info("%s: kept %d of %d frames (stride %d, sharpest of each window: %s) at %dx%d", source, len(keep),
             n, stride, cfg.select_sharpest, work_hw[1], work_hw[0])
    return df


def read_frame_index(path) -> pd.DataFrame:
    """Read a frame index written by :func:`extract_frames` (attrs included)."""
    return pd.read_parquet(path)
