"""Ground-truth point-cloud fusion of a reconstructed sequence, and TSDF integration.

:func:`fuse_pointcloud` follows Sedaghat & Brox's recipe for the paper's GT clouds: merge the depth
maps of all frames with their poses, isolate the object from the background (the ground plane found
by RANSAC plus the vertical cylinder the cameras circle), remove outliers, sample exactly
``n_points`` points and smooth them with a 3D Laplacian filter. Every length threshold is a
fraction of the camera-path radius, so the same configuration works in metres (RGBD) and in SfM
units (COLMAP).

:func:`integrate_tsdf` fuses the frames into an Open3D ``VoxelBlockGrid`` (metric RGBD data) and
extracts a surface point cloud and mesh.

"Up" is unknown for reconstructions (the world frame is the first camera's): it is estimated from
the cameras (normal of the plane of the camera centres, signed by the cameras' average "up" image
axis) and refined by the ground plane's normal, oriented towards the cameras.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import open3d as o3d
import open3d.core as o3c
from tqdm import tqdm

from vpdr.geometry import camera_centre, depth_to_points, invert_pose, opencv_to_colmap_intrinsics
from vpdr.parallel import map_pieces

log = logging.getLogger(__name__)

DEVICE = "CPU:0"
SAMPLINGS = ("voxel_random", "fps")


@dataclass
class FuseConfig:
    """Options of :func:`fuse_pointcloud`. Lengths are fractions of the camera-path radius r."""

    n_points: int = 30000
    """Points in the output cloud (the paper's 3 x 10^4)."""
    min_confidence: float = 0.5
    """Depth pixels with D_conf below this are not fused."""
    pixel_stride: int = 1
    """Back-project every k-th pixel in each direction (memory on long, large sequences)."""
    edge_threshold: float = 0.03
    """Drop pixels whose 3x3 neighbourhood spans a relative depth jump above this (flying pixels at
    silhouettes, which fall between object and background)."""
    merge_voxel: float = 0.004
    """Voxel size (x r) of the merged cloud: points in one voxel are averaged (noise, memory)."""
    min_density: float = 1.5
    """If fewer than this many times ``n_points`` remain, merge again with a smaller voxel (once)."""
    isolate: bool = True
    """Cut the object out of the scene (ground plane + camera cylinder); False keeps everything."""
    precut_radius: float = 1.0
    """Before merging, drop points farther than this (x r) from the axis of the camera circle (walls
    and clutter outside the path: less to merge and a floor-dominated RANSAC)."""
    plane_distance: float = 0.01
    """RANSAC inlier distance (x r) of the ground plane."""
    plane_iterations: int = 1000
    """RANSAC iterations of ``segment_plane``."""
    plane_max_tilt_deg: float = 30.0
    """A plane is the ground only if its normal is within this angle of the camera-circle normal."""
    plane_samples: int = 200000
    """RANSAC runs on at most this many random points (segment_plane on 1.6M points took 11 s)."""
    plane_max_tries: int = 4
    """Planes tried (the largest first; walls are skipped) before giving up on a ground plane."""
    plane_margin: float = 0.02
    """Points must be this far (x r) above the ground plane."""
    cylinder_radius: float = 0.6
    """Radius (x r) of the vertical cylinder around the path centre that holds the object."""
    outlier_neighbours: int = 20
    """Statistical outlier removal: neighbours considered ..."""
    outlier_std_ratio: float = 2.0
    """... and the std-dev multiple of the mean neighbour distance beyond which a point goes."""
    sampling: str = "voxel_random"
    """``voxel_random``: uniform choice among the voxel-merged points (density is already even);
    ``fps``: Open3D farthest-point sampling (seconds to tens of seconds for 3e4 points)."""
    laplacian_iterations: int = 3
    """Passes of ``PointCloud.smooth_laplacian`` (0 = no smoothing). Synthetic chair, fraction of the
    object size (accuracy / completeness medians): none 0.16% / 0.34%, 3 passes of 10 neighbours
    0.08% / 0.44%, 5 passes of 20 neighbours 0.09% / 0.63% (thin parts shrink)."""
    laplacian_lambda: float = 0.5
    """Step of each Laplacian pass."""
    laplacian_knn: int = 10
    """Neighbours of the Laplacian."""
    seed: int = 0
    """Seed of the random sampling."""
    threads: int = 1
    """Frames back-projected in parallel (set from the rule's ``threads:``)."""
    scheduler: str = ""
    """Address of a dask.distributed scheduler (e.g. ``tcp://10.0.0.1:8786``) for the per-frame
    back-projection; "" runs it here with the rule's threads."""


@dataclass
class TSDFConfig:
    """Options of :func:`integrate_tsdf` (metric data; lengths in metres)."""

    voxel_size: float = 0.006
    """TSDF voxel size."""
    trunc_voxel_multiplier: float = 4.0
    """Truncation in voxels; keep it under the thinnest part (5 cm chair legs: 8 cm ruined them)."""
    depth_max: float = 4.0
    """Depth beyond this is not integrated."""
    block_count: int = 4000
    """Initial number of 16^3 voxel blocks; grows when needed. Blocks are allocated up front
    (50000 blocks are 4 GB of tsdf/weight/colour)."""
    weight_threshold: float = 3.0
    """Surface voxels seen fewer times than this are not extracted."""


def _check_fuse_inputs(D, D_conf, K, R, T):
    D = np.asarray(D)
    if D.ndim != 3:
        raise ValueError(f"D: expected (N, H, W) depth, got {D.shape}")
    N = len(D)
    if D_conf is not None and np.shape(D_conf) != D.shape:
        raise ValueError(f"D_conf: expected {D.shape} like D, got {np.shape(D_conf)}")
    K = np.asarray(K, np.float64)
    if K.shape == (3, 3):
        K = np.broadcast_to(K, (N, 3, 3))
    for name, a, tail in (("K", K, (3, 3)), ("R", R, (3, 3)), ("T", T, (3,))):
        if np.shape(a) != (N, *tail):
            raise ValueError(f"{name}: expected {(N, *tail)} for {N} depth maps, got {np.shape(a)}")
    if N < 2:
        raise ValueError(f"D: need at least 2 frames to fuse, got {N}")
    return D, K, np.asarray(R, np.float64), np.asarray(T, np.float64)


def edge_mask(depth: np.ndarray, threshold: float) -> np.ndarray:
    """(H, W) bool: pixels whose 3x3 window spans a relative depth jump above ``threshold``."""
    d = np.asarray(depth, np.float32)
    valid = d > 0
    k = np.ones((3, 3), np.uint8)
    dmax = cv2.dilate(np.where(valid, d, np.float32(0)), k)
    dmin = cv2.erode(np.where(valid, d, np.float32(1e30)), k)  # holes do not make edges
    return valid & (dmax - dmin > threshold * d)


def camera_frame_of_path(R, T):
    """Centre, up direction and radius of the circle the cameras move on.

    Up is the normal of the least-squares plane of the camera centres, signed so that it points
    against the cameras' mean image-down axis (cameras are held upright). The centre and radius
    come from an algebraic (Kasa) circle fit in that plane, which is exact for partial arcs (the
    mean of the centres of a 270 deg arc is 0.3 r off the circle's centre).

    Args:
        R: (N, 3, 3), T: (N, 3) world-to-camera poses.

    Returns:
        dict: ``centre`` (3,), ``up`` (3,) unit, ``radius`` float, ``C`` (N, 3) camera centres.
    """
    C = camera_centre(R, T)
    mu = C.mean(0)
    _, S, Vt = np.linalg.svd(C - mu)
    up = Vt[2]
    down_axes = R[:, 1, :]  # camera y axes (image down) in world coordinates
    if np.dot(up, down_axes.mean(0)) > 0:
        up = -up
    e1, e2 = Vt[0], Vt[1]
    x, y = (C - mu) @ e1, (C - mu) @ e2
    # Kasa fit: x^2 + y^2 = 2 a x + 2 b y + c (linear least squares; hand-written, no library fits).
    A = np.stack([2 * x, 2 * y, np.ones_like(x)], axis=1)
    sol, *_ = np.linalg.lstsq(A, x**2 + y**2, rcond=None)
    a, b, c = sol
    r2 = c + a**2 + b**2
    if len(C) >= 3 and r2 > 0 and np.isfinite(r2) and S[1] > 1e-6 * max(S[0], 1e-30):
        centre = mu + a * e1 + b * e2
        radius = float(np.sqrt(r2))
    else:  # collinear cameras: no circle
        centre = mu
        radius = float(np.median(np.linalg.norm(C - mu, axis=1)))
    return {"centre": centre, "up": up, "radius": max(radius, 1e-12), "C": C}


def voxel_mean(points: np.ndarray, voxel: float) -> np.ndarray:
    """Average the points that fall into each cubic voxel of side ``voxel``.

    NumPy sort-based (``np.unique`` + ``np.bincount``): Open3D's legacy ``voxel_down_sample`` took
    48 s on the 3.5M points of one 45-frame 320x240 sequence, this takes about a second.

    Args:
        points: (M, 3) float64.

    Returns:
        (V, 3) float64 voxel means.
    """
    if len(points) == 0:
        return points.reshape(0, 3)
    q = np.floor(points / voxel).astype(np.int64)
    q -= q.min(0)
    dims = q.max(0) + 1
    key = (q[:, 0] * dims[1] + q[:, 1]) * dims[2] + q[:, 2]
    _, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    sums = np.stack([np.bincount(inv, weights=points[:, k], minlength=len(cnt)) for k in range(3)], axis=1)
    return sums / cnt[:, None]


def _frame_points(piece) -> np.ndarray:
    """World points of one frame (a piece of :func:`_merge_depth`): (M, 3) float64.

    ``piece``: (depth (H, W), confidence (H, W) or None, K (3, 3), camera-to-world Rc (3, 3), Tc (3,),
    cfg, keep_region or None); only per-frame arrays, so that it can go to another process.
    """
    d, conf, K, Rc, Tc, cfg, keep_region = piece
    s = max(1, int(cfg.pixel_stride))
    d = np.asarray(d, np.float64)
    valid = np.isfinite(d) & (d > 0)
    if conf is not None:
        valid &= np.asarray(conf) >= cfg.min_confidence
    if cfg.edge_threshold > 0:
        valid &= ~edge_mask(np.where(valid, d, 0.0), cfg.edge_threshold)
    X = depth_to_points(np.where(valid, d, 0.0), K)[::s, ::s][valid[::s, ::s]] @ Rc.T + Tc
    if keep_region is not None and len(X):
        centre, up, radius = keep_region
        rel = X - centre
        X = X[np.sum(rel**2, 1) - (rel @ up) ** 2 < radius**2]
    return X


def _merge_depth(D, D_conf, K, R, T, cfg: FuseConfig, voxel: float, keep_region=None):
    """Back-project all frames into the world and voxel-merge; returns (M, 3) float64.

    ``keep_region``: optional (centre (3,), up (3,), radius): points farther than ``radius`` from
    the vertical axis are dropped before merging (walls and clutter outside the camera path).
    The frames are back-projected in parallel (``cfg.threads`` / ``cfg.scheduler``), a few at a time
    to bound the memory, and merged in frame order: the result does not depend on the workers.
    """
    Rc, Tc = invert_pose(R, T)  # camera-to-world
    workers = max(1, int(cfg.threads))
    chunk = 1 if workers == 1 and not cfg.scheduler else 4 * workers
    merged = np.zeros((0, 3))
    batch: list[np.ndarray] = []
    n_batch = 0
    N = len(D)
    bar = tqdm(total=N, desc="fuse: merge depth", disable=not sys.stderr.isatty())
    for start in range(0, N, chunk):
        idx = range(start, min(start + chunk, N))
        pieces = [(D[i], None if D_conf is None else D_conf[i], K[i], Rc[i], Tc[i], cfg, keep_region)
                  for i in idx]
        for i, X in zip(idx, map_pieces(_frame_points, pieces, workers, cfg.scheduler), strict=True):
            if len(X):
                batch.append(X)
                n_batch += len(X)
            if batch and (n_batch > 5_000_000 or i == N - 1):
                merged = voxel_mean(np.concatenate(batch + [merged]), voxel)
                batch, n_batch = [], 0
        bar.update(len(idx))
    bar.close()
    return merged


def _ground_plane(pts, path, r, cfg: FuseConfig):
    """Largest plane whose normal is near ``up``, oriented towards the cameras; or None.

    Returns (n (3,), d, inlier count) with ``n . x + d > 0`` on the cameras' side.
    """
    rng = np.random.default_rng(cfg.seed)
    sub = pts[rng.choice(len(pts), cfg.plane_samples, replace=False)] if len(pts) > cfg.plane_samples else pts
    rest = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(sub))
    for _ in range(cfg.plane_max_tries):
        if len(rest.points) < 100:
            return None
        model, inl = rest.segment_plane(cfg.plane_distance * r, 3, cfg.plane_iterations)
        n = np.asarray(model[:3], np.float64)
        d = float(model[3])
        norm = np.linalg.norm(n)
        n, d = n / norm, d / norm
        if np.mean(path["C"] @ n + d) < 0:  # cameras above the plane
            n, d = -n, -d
        tilt = np.degrees(np.arccos(np.clip(n @ path["up"], -1, 1)))
        if tilt <= cfg.plane_max_tilt_deg:
            n_inl = int(np.sum(np.abs(pts @ n + d) < cfg.plane_distance * r))
            return n, d, n_inl
        rest = rest.select_by_index(inl, invert=True)
    return None


def _merge_and_isolate(D, D_conf, K, R, T, cfg, path, voxel, info):
    """Merge the frames at ``voxel`` and cut out the object; returns (pcd, info, timings)."""
    info = dict(info)
    timings = {}
    r = path["radius"]
    t = time.perf_counter()
    region = (path["centre"], path["up"], cfg.precut_radius * r) if cfg.isolate else None
    pts = _merge_depth(D, D_conf, K, R, T, cfg, voxel, region)
    timings["merge"] = time.perf_counter() - t
    info["n_merged"] = len(pts)
    if len(pts) == 0:
        raise ValueError("fuse_pointcloud: no valid depth to fuse (all zero, or below min_confidence)")
    t = time.perf_counter()
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    if cfg.isolate:
        o3d.utility.random.seed(cfg.seed)  # RANSAC
        plane = _ground_plane(pts, path, r, cfg)
        up, centre = path["up"], path["centre"]
        keep = np.ones(len(pts), bool)
        if plane is None:
            log.warning("fuse_pointcloud: no ground plane found; isolating the object by the cylinder only")
        else:
            n, d, n_inl = plane
            up = n
            info["plane"] = np.array([*n, d])
            info["n_plane_inliers"] = n_inl
            keep &= pts @ n + d > cfg.plane_margin * r
        rel = pts - centre
        horiz = rel - np.outer(rel @ up, up)
        keep &= np.linalg.norm(horiz, axis=1) < cfg.cylinder_radius * r
        info["up"] = up
        pcd = pcd.select_by_index(np.flatnonzero(keep))
    info["n_isolated"] = len(pcd.points)
    if len(pcd.points) < cfg.outlier_neighbours + 1:
        raise ValueError(f"fuse_pointcloud: only {len(pcd.points)} points left after isolating the object "
                         f"(cylinder radius {cfg.cylinder_radius} x path radius {r:.3g}); is the object at "
                         "the centre of the camera path?")
    pcd, _ = pcd.remove_statistical_outlier(cfg.outlier_neighbours, cfg.outlier_std_ratio)
    info["n_inliers"] = len(pcd.points)
    timings["isolate"] = time.perf_counter() - t
    return pcd, info, timings


def fuse_pointcloud(D, D_conf, K, R, T, cfg: FuseConfig | None = None):
    """Fuse a sequence's depth maps into the object's ground-truth point cloud.

    Args:
        D: (N, H, W) z-depth, metres or SfM units, 0 = invalid.
        D_conf: (N, H, W) confidence in [0, 1] (or None: every valid pixel is trusted).
        K: (N, 3, 3) or (3, 3) OpenCV intrinsics.
        R: (N, 3, 3), T: (N, 3) world-to-camera poses (units of D).
        cfg: options (defaults: :class:`FuseConfig`).

    Returns:
        (points (n_points, 3) float64 in the world frame and units of the poses, info dict with
        ``up`` (3,), ``centre`` (3,), ``path_radius``, ``plane`` (a, b, c, d) or None, point counts per
        stage (``n_merged``, ``n_isolated``, ``n_inliers``), ``merge_voxel`` (after adapting to the
        data's density), ``with_replacement`` (fewer distinct points than ``n_points``) and
        ``timings`` (seconds per stage)).

    Raises:
        ValueError: shapes, or no valid depth left to fuse.
    """
    cfg = cfg or FuseConfig()
    if cfg.sampling not in SAMPLINGS:
        raise ValueError(f"FuseConfig.sampling must be one of {SAMPLINGS}, got {cfg.sampling!r}")
    D, K, R, T = _check_fuse_inputs(D, D_conf, K, R, T)
    path = camera_frame_of_path(R, T)
    r = path["radius"]
    info = {"path_radius": r, "centre": path["centre"], "up": path["up"], "plane": None}
    voxel = cfg.merge_voxel * r
    for attempt in range(2):
        pcd, info, timings = _merge_and_isolate(D, D_conf, K, R, T, cfg, path, voxel, info)
        M = len(pcd.points)
        if M >= cfg.min_density * cfg.n_points or attempt == 1:
            break
        # Too few points for an even sample: the surface density goes as 1 / voxel^2.
        voxel *= max(np.sqrt(M / (cfg.min_density * cfg.n_points)), 0.25)
        log.info("fuse_pointcloud: %d points for %d samples; merging again with voxel %.3g", M,
                 cfg.n_points, voxel)
    info["merge_voxel"] = voxel

    t = time.perf_counter()
    M = len(pcd.points)
    info["with_replacement"] = M < cfg.n_points
    if M < cfg.n_points:
        log.warning("fuse_pointcloud: %d points available for %d samples; sampling with replacement "
                    "(lower merge_voxel for a denser cloud)", M, cfg.n_points)
    if cfg.sampling == "fps" and M > cfg.n_points:
        pcd = pcd.farthest_point_down_sample(cfg.n_points)
    else:
        rng = np.random.default_rng(cfg.seed)
        idx = np.sort(rng.choice(M, cfg.n_points, replace=M < cfg.n_points))
        # Not select_by_index: it would drop the repeats of a with-replacement sample.
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(pcd.points)[idx]))
    timings["sample"] = time.perf_counter() - t

    t = time.perf_counter()
    if cfg.laplacian_iterations > 0:
        pcd = pcd.smooth_laplacian(cfg.laplacian_iterations, cfg.laplacian_lambda, cfg.laplacian_knn)
    timings["laplacian"] = time.perf_counter() - t
    info["timings"] = timings
    out = np.asarray(pcd.points, dtype=np.float64)
    log.info("fuse_pointcloud: %d merged -> %d isolated -> %d inliers -> %d points (r = %.3g)",
             info["n_merged"], info["n_isolated"], info["n_inliers"], len(out), r)
    return out, info


def write_ply(path, points: np.ndarray) -> None:
    """Write an (n, 3) point cloud as binary PLY via Open3D, atomically (temporary name, rename)."""
    points = np.asarray(points, np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points: expected (n, 3), got {points.shape}")
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}.ply")
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    if not o3d.io.write_point_cloud(str(tmp), pcd, write_ascii=False):
        raise OSError(f"{path}: could not write PLY")
    os.replace(tmp, path)


def read_ply(path) -> np.ndarray:
    """Read a PLY point cloud as (n, 3) float64 (ValueError if missing or empty)."""
    pcd = o3d.io.read_point_cloud(str(path))
    if len(pcd.points) == 0:
        raise ValueError(f"{path}: missing, unreadable or empty point cloud")
    return np.asarray(pcd.points, np.float64)


def integrate_tsdf(depths, K, R, T, colors=None, cfg: TSDFConfig | None = None):
    """Fuse metric depth maps into a TSDF ``VoxelBlockGrid`` (CPU:0) and extract its surface.

    Args:
        depths: (N, H, W) float32 z-depth in metres, 0 = hole.
        K: (3, 3) or (N, 3, 3) OpenCV intrinsics (converted to Open3D's +0.5 pixel centres here).
        R: (N, 3, 3), T: (N, 3) world-to-camera poses, metres.
        colors: optional (N, H, W, 3) uint8; without colour a constant grey is integrated (a
            depth-only grid cannot ``extract_point_cloud``).
        cfg: options (defaults: :class:`TSDFConfig`).

    Returns:
        dict: ``points`` (P, 3) float64 and ``normals`` (P, 3) of the zero level set, ``vertices``
        (V, 3), ``triangles`` (F, 3) of the marching-cubes mesh, ``seconds_per_frame``.
    """
    cfg = cfg or TSDFConfig()
    depths = np.asarray(depths, np.float32)
    if depths.ndim != 3:
        raise ValueError(f"depths: expected (N, H, W) metres, got {depths.shape}")
    N, H, W = depths.shape
    K = np.asarray(K, np.float64)
    if K.shape == (3, 3):
        K = np.broadcast_to(K, (N, 3, 3))
    for name, a, tail in (("K", K, (3, 3)), ("R", R, (3, 3)), ("T", T, (3,))):
        if np.shape(a) != (N, *tail):
            raise ValueError(f"{name}: expected {(N, *tail)}, got {np.shape(a)}")
    if colors is not None and np.shape(colors) != (N, H, W, 3):
        raise ValueError(f"colors: expected {(N, H, W, 3)}, got {np.shape(colors)}")
    dev = o3c.Device(DEVICE)
    vbg = o3d.t.geometry.VoxelBlockGrid(("tsdf", "weight", "color"), (o3c.float32, o3c.float32, o3c.float32),
                                        ((1,), (1,), (3,)), cfg.voxel_size, 16, cfg.block_count, dev)
    trunc = cfg.trunc_voxel_multiplier
    grey = np.full((H, W, 3), 0.5, np.float32)
    t0 = time.perf_counter()
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        for i in tqdm(range(N), desc="tsdf: integrate", disable=not sys.stderr.isatty()):
            # VoxelBlockGrid.integrate puts pixel centres at +0.5 (FACTS: 2.6-3.2 mm error otherwise).
            intr = o3c.Tensor(opencv_to_colmap_intrinsics(np.array(K[i])), o3c.float64)
            ext = np.eye(4)
            ext[:3, :3], ext[:3, 3] = R[i], T[i]
            ext = o3c.Tensor(ext, o3c.float64)
            depth = o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(depths[i][..., None]), device=dev))
            col = grey if colors is None else np.asarray(colors[i], np.float32) / 255.0
            # Float depth needs float colour.
            color = o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(col), device=dev))
            blocks = vbg.compute_unique_block_coordinates(depth, intr, ext, 1.0, cfg.depth_max, trunc)
            vbg.integrate(blocks, depth, color, intr, intr, ext, 1.0, cfg.depth_max, trunc)
        spf = (time.perf_counter() - t0) / N
        pcd = vbg.extract_point_cloud(cfg.weight_threshold)
        mesh = vbg.extract_triangle_mesh(cfg.weight_threshold)
    out = {"points": pcd.point.positions.numpy().astype(np.float64), "seconds_per_frame": spf}
    out["normals"] = pcd.point.normals.numpy().astype(np.float64) if "normals" in pcd.point else None
    out["vertices"] = mesh.vertex.positions.numpy().astype(np.float64)
    out["triangles"] = mesh.triangle.indices.numpy().astype(np.int64)
    return out
