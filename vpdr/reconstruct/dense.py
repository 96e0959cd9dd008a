"""Dense depth per RGB frame from the SfM cameras of its neighbouring frames.

COLMAP's PatchMatch stereo needs CUDA; pycolmap wheels built without it raise "Dense stereo
reconstruction requires CUDA or HIP". :func:`dense_depth` therefore runs a CPU multi-view method:
for each reference frame, OpenCV's semi-global matching (SGBM) on the rectified pair with each of
several neighbouring frames, each pair's disparity turned into z-depth in the reference camera,
then fused across neighbours (median of the estimates that agree) with a per-pixel confidence
(the fraction of neighbours that agree) and a validity mask (textureless pixels are invalid).
:func:`patch_match_available` tells whether COLMAP's PatchMatch can be used instead, and
:func:`patch_match_depth` runs it on the SfM model (CUDA builds of pycolmap only).

Measured on the synthetic car (FACTS): 0.5-0.6% median abs-rel error on 99% of object pixels,
0.065 s per pair, with ``stereoRectify(flags=0, alpha=0.5)``, a negative ``minDisparity`` and the
disparity range taken from the sparse points.

Depth is in the units of ``T`` (SfM units for COLMAP), z-depth in the reference camera, 0 = invalid.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from vpdr.geometry.transform import camera_centre, relative_pose
from vpdr.parallel import map_pieces

log = logging.getLogger(__name__)


@dataclass
class DenseConfig:
    """Options of :func:`dense_depth`."""

    # Neighbours per reference frame: the registered frames whose triangulation angle (at the
    # centre of the sparse points the frame sees) lies in [min_angle_deg, max_angle_deg], closest
    # to target_angle_deg first (small angles give imprecise depth, large ones hard matching).
    # Chosen by viewpoint, not by index, so unordered photo sets and loop closures work too.
    n_neighbours: int = 4
    min_angle_deg: float = 3.0
    max_angle_deg: float = 40.0
    target_angle_deg: float = 10.0
    # SGBM (OpenCV StereoSGBM, 3-way mode) on grey images.
    block_size: int = 5
    uniqueness_ratio: int = 10
    speckle_window: int = 100
    speckle_range: int = 2
    disp12_max_diff: int = 1  # left-right consistency check, pixels
    # Disparity search range: the sparse points' [1, 99] percentile range, widened by this
    # fraction on each side; at most max_disparities (a multiple of 16).
    disparity_margin: float = 0.2
    max_disparities: int = 256
    # Fusion: an estimate agrees when within `consistency` relative depth of the median; a pixel
    # is valid when at least `min_consistent` estimates agree (all of them where fewer exist) and
    # the agreeing ones are a majority of the pixel's estimates.
    consistency: float = 0.02
    min_consistent: int = 2
    # Textureless pixels are invalid: grey-level standard deviation (0-255 scale) in a
    # texture_window x texture_window box below texture_threshold.
    texture_threshold: float = 2.0
    texture_window: int = 7
    # Frames processed in parallel (OpenCV releases the GIL; its own threading is switched off).
    threads: int = 1
    # Address of a dask.distributed scheduler (e.g. tcp://10.0.0.1:8786) that computes the frames'
    # depth on a cluster; "" computes them here with the rule's threads.
    scheduler: str = ""
    # "auto": COLMAP PatchMatch when pycolmap has CUDA, else SGBM; "sgbm": always SGBM.
    method: str = "auto"


def patch_match_available() -> bool:
    """True when the installed pycolmap can run PatchMatch stereo (built with CUDA)."""
    try:
        import pycolmap
    except ImportError:
        return False
    return bool(getattr(pycolmap, "has_cuda", False))


def read_colmap_array(path) -> np.ndarray:
    """Read a COLMAP dense array (``stereo/depth_maps/*.bin``): a ``width&height&channels&`` text
    header, then float32 values in column-major order. Returns (H, W) or (H, W, C) float32."""
    with open(path, "rb") as f:
        header = b""
        while header.count(b"&") < 3:
            c = f.read(1)
            if not c:
                raise ValueError(f"{path}: not a COLMAP array (header ends early)")
            header += c
        w, h, c = (int(x) for x in header.split(b"&")[:3])
        data = np.fromfile(f, dtype=np.float32)
    if data.size != w * h * c:
        raise ValueError(f"{path}: header says {w}x{h}x{c} values, file holds {data.size}")
    arr = data.reshape((w, h, c), order="F").transpose(1, 0, 2)
    return arr[..., 0] if c == 1 else arr


def patch_match_depth(model_dir, image_dir, workspace, image_names: list[str], shape_hw: tuple[int, int],
                      threads: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """COLMAP PatchMatch stereo on an SfM model (pycolmap built with CUDA only).

    Runs COLMAP's undistortion into ``workspace``, PatchMatch with geometric consistency, and reads
    the filtered geometric depth maps. For PINHOLE / SIMPLE_PINHOLE models the undistorted camera
    is the input camera, so the depth maps line up with the input frames.

    Args:
        model_dir: the kept COLMAP model (``SfMResult.model_dir``).
        image_dir: the frames the model was built from.
        workspace: scratch folder for COLMAP's dense workspace.
        image_names: (N,) frame file names, the output order.
        shape_hw: (H, W) of the frames.

    Returns:
        D (N, H, W) float32 z-depth (SfM units, 0 = invalid); conf (N, H, W) float32, 1 where
        COLMAP's geometric-consistency filter kept the pixel, else 0.

    Raises:
        pycolmap's ValueError "Dense stereo reconstruction requires CUDA or HIP" without CUDA.
    """
    import pycolmap

    ws = Path(workspace)
    ws.mkdir(parents=True, exist_ok=True)
    pycolmap.undistort_images(str(ws), str(model_dir), str(image_dir), num_threads=threads)
    opt = pycolmap.PatchMatchOptions()
    opt.geom_consistency = True
    opt.filter = True
    opt.num_threads = threads
    pycolmap.patch_match_stereo(str(ws), options=opt)
    N, (H, W) = len(image_names), shape_hw
    D = np.zeros((N, H, W), np.float32)
    for i, name in enumerate(image_names):
        f = ws / "stereo" / "depth_maps" / f"{name}.geometric.bin"
        if not f.exists():
            continue  # unregistered frame
        d = read_colmap_array(f)
        if d.shape != (H, W):
            raise ValueError(f"{f}: depth map {d.shape} does not match the frames {(H, W)} (a distorted "
                             "camera model was undistorted to another size)")
        D[i] = np.where(np.isfinite(d) & (d > 0), d, 0.0)
    return D, (D > 0).astype(np.float32)


def _grey(img: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)


def texture_mask(grey: np.ndarray, window: int, threshold: float) -> np.ndarray:
    """(H, W) bool: pixels whose local grey-level standard deviation reaches ``threshold``."""
    g = grey.astype(np.float32)
    m = cv2.blur(g, (window, window))
    m2 = cv2.blur(g * g, (window, window))
    return np.sqrt(np.maximum(m2 - m * m, 0.0)) >= threshold


def _visible_points(K, R, T, P, H, W):
    """Camera-frame sparse points that project inside the image in front of the camera: (M, 3)."""
    if len(P) == 0:
        return np.zeros((0, 3))
    X = P @ R.T + T
    z = X[:, 2]
    front = z > 1e-9
    X = X[front]
    uv = X @ K.T
    uv = uv[:, :2] / uv[:, 2:3]
    inside = (uv[:, 0] >= 0) & (uv[:, 0] <= W - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= H - 1)
    return X[inside]


def pair_depth(grey_ref: np.ndarray, grey_src: np.ndarray, K: np.ndarray, R_rel: np.ndarray,
               T_rel: np.ndarray, X_ref: np.ndarray, cfg: DenseConfig) -> np.ndarray | None:
    """Z-depth of the reference frame from one rectified stereo pair.

    Args:
        grey_ref, grey_src: (H, W) uint8 grey images.
        K: (3, 3) intrinsics of both (OpenCV pixel centres).
        R_rel, T_rel: (3, 3), (3,) the source camera relative to the reference,
            ``p_src = R_rel p_ref + T_rel``.
        X_ref: (M, 3) sparse points in the reference camera frame (for the disparity range).

    Returns:
        (H, W) float32 depth, NaN where invalid; None when the pair cannot be rectified usefully.
    """
    H, W = grey_ref.shape
    # The epipole inside the image (forward motion) makes rectification degenerate.
    e = K @ T_rel if abs(T_rel[2]) > 1e-12 else None
    if e is not None:
        e = e[:2] / e[2]
        if -0.25 * W < e[0] < 1.25 * W and -0.25 * H < e[1] < 1.25 * H:
            return None
    R1, R2, P1, P2, _, _, _ = cv2.stereoRectify(K, None, K, None, (W, H), R_rel, T_rel.reshape(3, 1), flags=0,
                                                alpha=0.5)
    vertical = abs(P2[1, 3]) > abs(P2[0, 3])
    a = 1 if vertical else 0  # image axis along which the epipolar lines run
    f = P1[a, a]
    base = P2[a, 3] / P2[a, a]  # signed baseline along axis a (rectified frame)
    c_off = P1[a, 2] - P2[a, 2]
    flip = base > 0  # SGBM wants the matching pixel at a smaller coordinate in the second image

    # disparity range from the sparse points
    if len(X_ref) < 5:
        return None
    Xr = X_ref @ R1.T
    x1 = Xr @ P1[:3, :3].T
    x2 = (Xr @ P2[:3, :3].T) + P2[:3, 3]
    d = x1[:, a] / x1[:, 2] - x2[:, a] / x2[:, 2]
    d = d[np.isfinite(d) & (Xr[:, 2] > 0)]
    if len(d) < 5:
        return None
    lo, hi = np.percentile(d, [1, 99])
    margin = cfg.disparity_margin * max(hi - lo, 4.0)
    lo, hi = lo - margin, hi + margin
    if flip:
        lo, hi = -hi, -lo
    min_disp = int(math.floor(lo))
    num = int(math.ceil((hi - min_disp) / 16.0)) * 16
    num = max(16, min(num, cfg.max_disparities))

    m1x, m1y = cv2.initUndistortRectifyMap(K, None, R1, P1, (W, H), cv2.CV_32FC1)
    m2x, m2y = cv2.initUndistortRectifyMap(K, None, R2, P2, (W, H), cv2.CV_32FC1)
    r1 = cv2.remap(grey_ref, m1x, m1y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    r2 = cv2.remap(grey_src, m2x, m2y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    if vertical:
        r1, r2 = r1.T.copy(), r2.T.copy()
    if flip:
        r1, r2 = r1[:, ::-1].copy(), r2[:, ::-1].copy()
    bs = cfg.block_size
    sgbm = cv2.StereoSGBM_create(
        minDisparity=min_disp, numDisparities=num, blockSize=bs, P1=8 * bs * bs, P2=32 * bs * bs,
        disp12MaxDiff=cfg.disp12_max_diff, uniquenessRatio=cfg.uniqueness_ratio,
        speckleWindowSize=cfg.speckle_window, speckleRange=cfg.speckle_range, preFilterCap=63,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    # SGBM leaves empty the columns whose match for some disparity of the range would fall
    # outside the second image: the first minDisparity + numDisparities columns, and with a negative
    # minDisparity the last -minDisparity. Pad so that every reference column gets a disparity.
    pad_l, pad_r = max(0, min_disp + num), max(0, -min_disp)
    if pad_l or pad_r:
        r1 = cv2.copyMakeBorder(r1, 0, 0, pad_l, pad_r, cv2.BORDER_CONSTANT, value=0)
        r2 = cv2.copyMakeBorder(r2, 0, 0, pad_l, pad_r, cv2.BORDER_CONSTANT, value=0)
    disp = sgbm.compute(r1, r2)[:, pad_l:pad_l + r1.shape[1] - pad_l - pad_r].astype(np.float32) / 16.0
    valid = disp >= min_disp
    if flip:
        disp, valid = -disp[:, ::-1], valid[:, ::-1]
    if vertical:
        disp, valid = disp.T, valid.T
    with np.errstate(divide="ignore", invalid="ignore"):
        Zr = (-f * base / (disp - c_off)).astype(np.float32)
    valid &= np.isfinite(Zr) & (Zr > 0)
    Zr[~valid] = 0.0

    # back to the reference image grid: pixel ray r (z = 1) -> rectified ray R1 r
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    rays = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(K).T
    rr = rays @ R1.T
    pr = rr @ P1[:3, :3].T
    mx = (pr[..., 0] / pr[..., 2]).astype(np.float32)
    my = (pr[..., 1] / pr[..., 2]).astype(np.float32)
    Z = cv2.remap(Zr, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    # a pixel is valid only if all four interpolation neighbours were
    ok = cv2.remap(valid.astype(np.float32), mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                   borderValue=0) > 0.999
    depth = Z / rr[..., 2].astype(np.float32)  # rectified z -> reference z along the same ray
    depth[~ok] = np.nan
    return depth


def select_neighbours(i: int, registered: np.ndarray, C: np.ndarray, X0: np.ndarray, cfg: DenseConfig
                      ) -> list[int]:
    """Neighbour frames for reference frame ``i`` (see :class:`DenseConfig`).

    Args:
        registered: (N,) bool; C: (N, 3) camera centres; X0: (3,) the point the angles are measured at.

    Returns:
        up to ``cfg.n_neighbours`` frame indices, best first (ties: nearer in index first).
    """
    idx = np.flatnonzero(registered)
    idx = idx[idx != i]
    a = C[i] - X0
    b = C[idx] - X0
    cos = b @ a / np.maximum(np.linalg.norm(a) * np.linalg.norm(b, axis=1), 1e-12)
    ang = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    ok = (ang >= cfg.min_angle_deg) & (ang <= cfg.max_angle_deg)
    idx, ang = idx[ok], ang[ok]
    order = np.lexsort((np.abs(idx - i), np.abs(ang - cfg.target_angle_deg)))
    return [int(j) for j in idx[order[:cfg.n_neighbours]]]


def fuse_depths(depths: np.ndarray, cfg: DenseConfig) -> tuple[np.ndarray, np.ndarray]:
    """Fuse per-neighbour depth estimates of one frame.

    Args:
        depths: (k, H, W) float32, NaN where an estimate is invalid.

    Returns:
        depth (H, W) float32 (0 = invalid): mean of the estimates within ``cfg.consistency``
        relative depth of their median (valid where ``min(cfg.min_consistent, n)`` of the pixel's
        n estimates agree and form a majority); conf (H, W) float32 in [0, 1]: the fraction of the k
        neighbours that agree (0 where invalid).
    """
    k = len(depths)
    H, W = depths.shape[1:]
    if k == 0:
        return np.zeros((H, W), np.float32), np.zeros((H, W), np.float32)
    have = np.isfinite(depths)
    cnt = have.sum(0)
    med = np.zeros((H, W), np.float32)
    any_ = cnt > 0
    med[any_] = np.nanmedian(depths[:, any_], axis=0)
    agree = have & (np.abs(np.nan_to_num(depths) - med[None]) <= cfg.consistency * med[None])
    n_ok = agree.sum(0)
    # at least min_consistent agreeing estimates where that many exist, and always a majority
    # (two estimates that disagree give nothing; a lone estimate passed SGBM's left-right check)
    need = np.minimum(cfg.min_consistent, cnt)
    valid = (n_ok >= need) & (2 * n_ok >= cnt) & any_
    depth = np.where(agree, np.nan_to_num(depths), 0.0).sum(0) / np.maximum(n_ok, 1)
    depth = np.where(valid, depth, 0.0).astype(np.float32)
    conf = np.where(valid, n_ok / k, 0.0).astype(np.float32)
    return depth, conf


def _frame_depth(piece) -> tuple[np.ndarray, np.ndarray] | None:
    """Depth and confidence of one reference frame (a piece of :func:`dense_depth`), or None.

    ``piece``: (frame index, (H, W) uint8 grey reference, [(grey source, R_rel (3, 3), T_rel (3,)),
    ...] for its neighbours, K (3, 3), (M, 3) sparse points in the reference camera, cfg). Only
    per-frame arrays, so that it can be sent to another process or machine.
    """
    _, grey, pairs, K, Xi, cfg = piece
    ests = [d for g_src, R_rel, T_rel in pairs
            if (d := pair_depth(grey, g_src, K, R_rel, T_rel, Xi, cfg)) is not None]
    if not ests:
        return None
    depth, c = fuse_depths(np.stack(ests), cfg)
    tex = texture_mask(grey, cfg.texture_window, cfg.texture_threshold)
    depth[~tex] = 0.0
    c[~tex] = 0.0
    return depth, c


def dense_depth(images: np.ndarray, K: np.ndarray, R: np.ndarray, T: np.ndarray, points3D: np.ndarray,
                cfg: DenseConfig | None = None, registered: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """Dense z-depth and confidence for every frame of a sequence.

    Args:
        images: (N, H, W, 3) uint8 RGB frames (undistorted, pinhole ``K``).
        K: (3, 3) intrinsics, OpenCV pixel centres.
        R: (N, 3, 3), T: (N, 3) world-to-camera poses (NaN allowed where not registered).
        points3D: (P, 3) sparse SfM points (world frame, units of T), for the depth ranges.
        cfg: options.
        registered: (N,) bool, frames with a pose (default: frames whose pose is finite).

    Returns:
        D: (N, H, W) float32 z-depth in the units of T, 0 where invalid (and for unregistered
        frames); conf: (N, H, W) float32 in [0, 1], 0 where invalid.
    """
    cfg = cfg or DenseConfig()
    images = np.asarray(images)
    if images.ndim != 4 or images.shape[-1] != 3 or images.dtype != np.uint8:
        raise ValueError(f"images: expected (N, H, W, 3) uint8, got {images.shape} {images.dtype}")
    N, H, W = images.shape[:3]
    K = np.asarray(K, dtype=np.float64)
    R = np.asarray(R, dtype=np.float64)
    T = np.asarray(T, dtype=np.float64)
    points3D = np.asarray(points3D, dtype=np.float64).reshape(-1, 3)
    if K.shape != (3, 3):
        raise ValueError(f"K: expected (3, 3), got {K.shape}")
    if R.shape != (N, 3, 3) or T.shape != (N, 3):
        raise ValueError(f"R, T: expected ({N}, 3, 3) and ({N}, 3), got {R.shape} and {T.shape}")
    finite = np.isfinite(R).all((1, 2)) & np.isfinite(T).all(1)
    registered = finite if registered is None else np.asarray(registered, dtype=bool) & finite
    if registered.shape != (N,):
        raise ValueError(f"registered: expected ({N},), got {registered.shape}")
    if cfg.method not in ("auto", "sgbm"):
        raise ValueError(f"DenseConfig.method: expected 'auto' or 'sgbm', got {cfg.method!r}")
    if cfg.method == "auto" and patch_match_available():
        # PatchMatch needs COLMAP's workspace (the SfM model and the frame files), which this
        # array API does not have: the caller runs patch_match_depth on SfMResult.model_dir.
        log.warning("pycolmap has CUDA: patch_match_depth(SfMResult.model_dir, ...) can replace SGBM here")

    D = np.zeros((N, H, W), np.float32)
    conf = np.zeros((N, H, W), np.float32)
    if registered.sum() < 2:
        log.warning("dense depth: %d registered frame(s), need 2; all depth invalid", registered.sum())
        return D, conf
    greys = [_grey(im) for im in images]
    C = np.full((N, 3), np.nan)
    C[registered] = camera_centre(R[registered], T[registered])

    pieces = []
    for i in np.flatnonzero(registered).tolist():
        Xi = _visible_points(K, R[i], T[i], points3D, H, W)
        if len(Xi) < 5:
            log.info("dense depth: frame %d sees fewer than 5 sparse points", i)
            continue
        X0 = np.median((Xi - T[i]) @ R[i], axis=0)  # centre of the visible points, world frame
        pairs = [(greys[j], *relative_pose(R[i], T[i], R[j], T[j]))
                 for j in select_neighbours(i, registered, C, X0, cfg)]
        pieces.append((i, greys[i], pairs, K, Xi, cfg))

    prev_threads = cv2.getNumThreads()
    cv2.setNumThreads(1)  # parallel over frames instead; keeps the total at cfg.threads
    try:
        outs = map_pieces(_frame_depth, pieces, workers=max(1, cfg.threads), scheduler=cfg.scheduler,
                          desc="dense depth")
    finally:
        cv2.setNumThreads(prev_threads)
    for (i, *_), out in zip(pieces, outs, strict=True):
        if out is None:
            log.info("dense depth: frame %d has no usable neighbour pair", i)
            continue
        D[i], conf[i] = out
    return D, conf
