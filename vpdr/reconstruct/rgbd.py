"""RGBD camera tracking (KinectFusion-style) with Open3D's tensor API, on device ``CPU:0``.

Two trackers, chosen by :attr:`RGBDConfig.method` (default ``"hybrid"``: it meets the targets on
both the real 7-Scenes RedKitchen frames and the synthetic chairs; frame-to-model meets them on
7-Scenes only; benchmarks/bench_rgbd.py measures both):

- ``"frame_to_model"``: each frame is registered (PointToPlane ICP) to a ray-cast of a TSDF
  ``VoxelBlockGrid`` that fuses all frames so far (``open3d.t.pipelines.slam.Model``), as in
  KinectFusion.
- ``"hybrid"``: colour + depth odometry (``rgbd_odometry_multi_scale``, Hybrid) of every frame
  against the current keyframe, then a pose graph over all frames with loop-closure edges between
  keyframes that see the same part of the scene, optimized with Open3D's legacy
  ``global_optimization``.

Both handle tracking failures (Open3D raises ``RuntimeError: Singular 6x6 linear system`` on
degenerate frames, and a converged but wrong registration shows as low fitness): a failed frame is
retried with the other tracker, then predicted with a constant-velocity model and flagged
``tracked = False`` (and not fused into the model); after ``max_consecutive_failures`` failures in a
row the sequence stops with a stated reason. :func:`track_rgbd` never raises on a tracking
failure; it raises ``ValueError`` only on bad input (shapes, depth units), naming the sequence.

Poses follow vpdr's convention (world to camera, OpenCV axes, metres); the world frame is the
first frame's camera.
"""

from __future__ import annotations

import contextlib
import logging
import re
import sys
import time
from dataclasses import dataclass, field

import cv2
import numpy as np
import open3d as o3d
import open3d.core as o3c
from tqdm import tqdm

from vpdr.geometry import (
    align_poses_axes,
    align_poses_sim3,
    camera_centre,
    geodesic_angle,
    invert_pose,
    opencv_to_colmap_intrinsics,
    scale_intrinsics,
)

log = logging.getLogger(__name__)

METHODS = ("frame_to_model", "hybrid")
DEVICE = "CPU:0"  # Open3D defaults some constructors to CUDA:0; the only device here is the CPU.
_RAYCAST_DOWN = 8  # Open3D's VoxelBlockGrid.ray_cast range_map_down_factor (Model uses the default)


@dataclass
class RGBDConfig:
    """Options of :func:`track_rgbd`. Lengths in metres (RGBD depth is metric)."""

    method: str = "hybrid"
    """Tracker: ``"hybrid"`` (colour+depth odometry against keyframes + pose graph with loop
    closures; meets the targets on 7-Scenes and on the synthetic chairs) or ``"frame_to_model"``
    (TSDF model, PointToPlane; good on 7-Scenes, loses the synthetic chairs). See
    benchmarks/results/rgbd.csv."""
    fallback: bool = True
    """When a frame fails with the chosen tracker, retry it with the other one before predicting it."""
    working_scale: float = 0.5
    """Images are resized by this factor before tracking (speed; poses do not depend on it)."""
    depth_min: float = 0.1
    """Depth below this (metres) is ignored."""
    depth_max: float = 4.0
    """Depth beyond this (metres) is ignored (noisy far measurements)."""
    plausible_median_depth: tuple[float, float] = (0.2, 20.0)
    """Range (metres) the median valid depth of a sequence must fall in; outside it the depth is in
    the wrong units (e.g. metres written where millimetres were expected) and a ValueError is raised."""
    min_valid_fraction: float = 0.01
    """Minimum fraction of valid (> 0) depth pixels over the sequence; below it, a ValueError."""
    min_frame_valid_fraction: float = 0.05
    """A frame with fewer valid depth pixels in [depth_min, depth_max] is not tracked (predicted)."""
    min_fitness: float = 0.3
    """Minimum fraction of pixels with a correspondence for a registration to be accepted. Hybrid
    odometry counts it over the source frame's pixels with depth in [depth_min, depth_max]: its
    fitness is over all pixels, so a view of the far room (measured: 32-48% of a chair video's
    pixels beyond depth_max for 3 frames) fell below 0.3 at the right pose and the track was lost
    for the rest of the video. Over 30 chair videos (2868 registrations from the true, a rest and a
    two-step start; benchmarks/recorded/rgbd_fitness.csv): the right ones >= 0.42 of the usable
    pixels (21 of them < 0.3 of all pixels); fitness does not tell a wrong registration (median
    0.58) from a right one (0.68): it only guards against degenerate ones; wrong ones show in the
    inlier RMSE and the quality gate."""
    max_consecutive_failures: int = 10
    """After this many failed frames in a row the sequence stops (remaining frames untracked)."""
    # --- frame-to-model (TSDF) ---
    voxel_size: float = 0.01
    """TSDF voxel size (metres) of the tracking model."""
    trunc_voxel_multiplier: float = 4.0
    """TSDF truncation in voxels (4 cm at 1 cm voxels: below the thickness of thin parts, e.g. 5 cm
    chair legs; 8 voxels ruined them)."""
    block_count: int = 4000
    """Initial number of 16^3 voxel blocks of the hash map; it grows when needed, and each block is
    allocated up front (40000 blocks: 2.7 GB peak; 7-Scenes frames 0-149 at 1 cm use 1109)."""
    icp_distance: float = 0.07
    """Maximum point-to-model distance (metres) of an ICP correspondence."""
    f2m_iterations: tuple[int, ...] = (6, 3, 1)
    """ICP iterations per pyramid level (finest first, Open3D's order)."""
    predict_motion: bool = True
    """Start each registration from a constant-velocity prediction (else from the previous pose)."""
    f2m_double_raycast: bool = False
    """Ray-cast the model twice per frame: Open3D's first ray-cast after the view needs more range
    fragments than allocated ("Could not generate full range map") leaves block-shaped holes."""
    f2m_odometry_init: bool = False
    """Frame-to-model: start ICP from hybrid odometry against the last tracked frame (large steps:
    ICP's projective association needs the surfaces within ``icp_distance``); else from the
    constant-velocity prediction."""
    # --- hybrid odometry ---
    first_step_retry: bool = True
    """Hybrid: the first step has no motion to predict it from, so it starts at the identity and can
    converge to a wrong pose. With this on, frame 1 is also registered starting from the motion of
    the step 1 -> 2 and the registration with the lower inlier RMSE starts the track (2 extra
    registrations per sequence). Measured (benchmarks/bench_rgbd_start.py, 30 chair walk-arounds of
    the learning bench, 7-13 deg steps): off, 3 first steps 4.0-4.9 deg and 7-10 cm off with every
    later step within 0.1 deg (inlier RMSE 0.007-0.010 against 0.0014-0.0016 from the right start), and the
    gate excluded those 3 sequences for the break; on, every first step within 0.08 deg."""
    odometry_iterations: tuple[int, ...] = (20, 10, 5)
    """Hybrid odometry iterations per pyramid level (finest first, Open3D's order)."""
    depth_outlier_trunc: float = 0.07
    """Hybrid odometry: depth residuals above this (metres) are outliers."""
    keyframe_angle_deg: float = 8.0
    """A new keyframe starts when the view rotated this much from the current keyframe."""
    keyframe_translation: float = 0.15
    """... or the camera moved this far (metres) from it."""
    keyframe_min_fitness: float = 0.6
    """... or the frame's overlap (fitness) with it fell below this."""
    loop_closure: bool = True
    """Add pose-graph edges between non-consecutive keyframes that view the same region."""
    loop_max_angle_deg: float = 30.0
    """Loop-closure candidates: keyframe pairs whose viewing directions differ by less than this ..."""
    loop_max_distance: float = 0.5
    """... and whose centres are closer than this fraction of the keyframe's median depth (the views
    then overlap)."""
    loop_min_gap: int = 3
    """... and that are at least this many keyframes apart ..."""
    loop_min_travel_deg: float = 60.0
    """... and between which the camera travelled at least this much (sum of keyframe-to-keyframe
    rotations plus translations / median depth, in degrees): a revisit, not a temporal neighbour
    that the odometry chain already links (trying those cost 2-5x the tracking time on the chairs
    and none passed the fitness test)."""
    loop_min_fitness: float = 0.4
    """A loop-closure registration is kept only above this fitness."""
    information_distance: float = 0.07
    """Correspondence distance (metres) for the edges' information matrices."""
    pose_graph_edge_prune: float = 0.25
    """Open3D's edge_prune_threshold: uncertain edges whose line process falls below it are dropped."""
    timeout_s: float = 3600.0
    """Wall-clock limit of the tracking, checked between frames: when it runs out, the frames
    tracked so far are kept and the sequence is reported "stopped" (a job must not run on for hours
    on bad input)."""
    deterministic: bool = True
    """Run Open3D single-threaded while tracking (``open3d.utility.set_max_threads(1)``): its
    multi-threaded reductions change the poses by ~1e-4 from run to run (measured: max |dR| 7e-5 on
    a 12-frame chair, with or without OpenMP limits), at 1.4x the time (0.11 vs 0.08 s for those
    12 frames at 2 threads). Single-threaded is not bit for bit either: the odometry's last bits also
    follow where Open3D's buffers sit in memory, so fresh processes differ by up to 1e-4 as well
    (README, repeatability)."""


@dataclass
class RGBDResult:
    """Output of :func:`track_rgbd`.

    Attributes:
        R: (N, 3, 3) float64 world-to-camera rotations (world = first frame's camera).
        T: (N, 3) float64 world-to-camera translations, metres.
        tracked: (N,) bool; False for frames that were predicted (constant velocity) or never reached.
        fitness: (N,) float64 fraction of pixels with a correspondence in the accepted registration
            (1 for the first frame, NaN for untracked frames).
        inlier_rmse: (N,) float64 residual RMSE of the accepted registration (metres; hybrid mixes
            depth and intensity residuals), NaN for untracked frames.
        method: the configured tracker; ``methods_used`` (N,) str says which one registered each frame
            (``"first"``, ``"frame_to_model"``, ``"hybrid"``, ``"predicted"``, ``"stopped"``).
        status: ``"ok"`` or ``"stopped"``.
        reason: why the sequence stopped or which frames failed ("" if none).
        keyframes: indices of the keyframes (hybrid), else [].
        loop_closures: (i, j) keyframe pairs whose loop-closure edge survived the optimization.
        timings: seconds per stage (``tracking``, ``pose_graph``) and ``seconds_per_frame``.
    """

    R: np.ndarray
    T: np.ndarray
    tracked: np.ndarray
    fitness: np.ndarray
    inlier_rmse: np.ndarray
    method: str
    methods_used: np.ndarray
    status: str = "ok"
    reason: str = ""
    keyframes: list[int] = field(default_factory=list)
    loop_closures: list[tuple[int, int]] = field(default_factory=list)
    timings: dict = field(default_factory=dict)

    @property
    def tracked_fraction(self) -> float:
        return float(np.mean(self.tracked))


class _TrackingFailure(Exception):
    """One frame could not be registered (Open3D error or implausible result)."""


def check_rgbd_inputs(colors, depths, K, cfg: RGBDConfig, name: str = "sequence"):
    """Check shapes and depth units of an RGBD sequence; raise ValueError naming ``name``.

    Args:
        colors: (N, H, W, 3) uint8 RGB.
        depths: (N, H, W) float depth in metres, 0 = hole.
        K: (3, 3) OpenCV intrinsics.

    Returns:
        (colors, depths float32, K float64) as NumPy arrays.
    """
    colors = np.asarray(colors)
    depths = np.asarray(depths)
    K = np.asarray(K, dtype=np.float64)
    if colors.ndim != 4 or colors.shape[-1] != 3 or colors.dtype != np.uint8:
        raise ValueError(f"{name}: colors must be (N, H, W, 3) uint8, got {colors.shape} {colors.dtype}")
    if depths.ndim != 3:
        raise ValueError(f"{name}: depths must be (N, H, W) metres, got shape {depths.shape}")
    if len(colors) != len(depths):
        raise ValueError(
            f"{name}: {len(colors)} RGB frames but {len(depths)} depth frames; every colour frame needs "
            "its depth frame (check the rgb/ and depth/ folders)"
        )
    if colors.shape[1:3] != depths.shape[1:3]:
        raise ValueError(
            f"{name}: RGB frames are {colors.shape[1:3]} but depth frames are {depths.shape[1:3]} (H, W); "
            "resize or register depth to colour first"
        )
    if len(colors) < 2:
        raise ValueError(f"{name}: need at least 2 RGBD frames to track, got {len(colors)}")
    if K.shape != (3, 3):
        raise ValueError(f"{name}: K must be (3, 3), got {K.shape}")
    if cfg.method not in METHODS:
        raise ValueError(f"RGBDConfig.method must be one of {METHODS}, got {cfg.method!r}")
    depths = np.nan_to_num(depths.astype(np.float32, copy=False), nan=0.0, posinf=0.0, neginf=0.0)
    depths[depths < 0] = 0.0
    sub = depths[:, ::4, ::4]  # the unit check needs no more than every 16th pixel
    valid = sub > 0
    frac = float(valid.mean())
    if frac < cfg.min_valid_fraction:
        raise ValueError(
            f"{name}: depth is all zero (or {100 * frac:.3f}% valid pixels): no depth measurements; check "
            "that depth/ holds uint16 PNGs in millimetres (0 = no measurement) matching the RGB frames"
        )
    med = float(np.median(sub[valid]))
    lo, hi = cfg.plausible_median_depth
    if med < lo:
        raise ValueError(
            f"{name}: median depth {med:.4g} m is below the plausible {lo} m: depth looks like metres "
            f"stored where millimetres were expected (about 1000x too small); write depth PNGs as uint16 "
            "millimetres (multiply metres by 1000)"
        )
    if med > hi:
        raise ValueError(
            f"{name}: median depth {med:.4g} m is above the plausible {hi} m: depth looks like millimetres "
            "passed as metres (about 1000x too large); divide by 1000 (vpdr.io.sequence.read_depth_png "
            "does this)"
        )
    return colors, depths, K


def _resize(colors, depths, K, scale):
    if scale == 1.0:
        return colors, depths, K
    N, H, W = depths.shape
    w, h = max(1, round(W * scale)), max(1, round(H * scale))
    c = np.stack([cv2.resize(x, (w, h), interpolation=cv2.INTER_AREA) for x in colors])
    # Nearest keeps holes as holes instead of mixing them with valid depth.
    d = np.stack([cv2.resize(x, (w, h), interpolation=cv2.INTER_NEAREST) for x in depths])
    return c, d, scale_intrinsics(K, w / W, h / H)


def _o3d_images(color, depth, dev):
    # Float depth needs float colour in Open3D's RGBD kernels.
    c = o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(color, dtype=np.float32) / 255.0, device=dev))
    d = o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(depth[..., None]), device=dev))
    return c, d


def _o3d_message(e: Exception) -> str:
    """Open3D's error text without colour codes and C++ source locations."""
    msg = re.sub(r"\x1b\[[0-9;]*m", "", str(e)).strip()
    if "Singular 6x6" in msg:
        return "singular 6x6 linear system (too little geometry or texture to register)"
    return msg.split(": ", 1)[-1] if msg.startswith("[Open3D Error]") else msg


def _criteria(iterations):
    return [o3d.t.pipelines.odometry.OdometryConvergenceCriteria(int(n)) for n in iterations]


def _rot_angle_deg(P):
    return float(np.degrees(geodesic_angle(P[:3, :3])))


class _HybridOdometry:
    """Hybrid (colour + depth) RGBD odometry between two frames of the sequence."""

    def __init__(self, colors, depths, K, cfg: RGBDConfig, dev):
        self.cfg, self.dev = cfg, dev
        self.intr = o3c.Tensor(K, o3c.float64, dev)  # odometry unprojects at integer pixel centres
        self.colors, self.depths = colors, depths
        self._cache: dict[int, o3d.t.geometry.RGBDImage] = {}
        self._usable: dict[int, float] = {}
        self.params = o3d.t.pipelines.odometry.OdometryLossParams(
            depth_outlier_trunc=cfg.depth_outlier_trunc
        )
        self.criteria = _criteria(cfg.odometry_iterations)

    def rgbd(self, i):
        if i not in self._cache:
            if len(self._cache) > 64:  # keyframes come back; keep memory bounded anyway
                self._cache.pop(next(iter(self._cache)))
            c, d = _o3d_images(self.colors[i], self.depths[i], self.dev)
            self._cache[i] = o3d.t.geometry.RGBDImage(c, d)
        return self._cache[i]

    def register(self, src, tgt, init):
        """Source-to-target transform (p_tgt = T p_src, cameras' frames), fitness, rmse."""
        try:
            r = o3d.t.pipelines.odometry.rgbd_odometry_multi_scale(
                self.rgbd(src), self.rgbd(tgt), self.intr, o3c.Tensor(init), 1.0, self.cfg.depth_max,
                self.criteria, o3d.t.pipelines.odometry.Method.Hybrid, self.params,
            )
        except RuntimeError as e:  # "Singular 6x6 linear system" on degenerate frames
            raise _TrackingFailure(f"hybrid odometry {src}->{tgt}: {_o3d_message(e)}") from e
        T = r.transformation.numpy()
        usable = self.usable_fraction(src)
        if not np.all(np.isfinite(T)) or r.fitness < self.cfg.min_fitness * usable:
            raise _TrackingFailure(f"hybrid odometry {src}->{tgt}: fitness {r.fitness / max(usable, 1e-9):.2f} "
                                   f"of the pixels with depth in range ({r.fitness:.2f} of all)")
        return T, float(r.fitness), float(r.inlier_rmse)

    def usable_fraction(self, i):
        """Fraction of frame i's pixels with depth in [depth_min, depth_max] (cached: keyframes recur)."""
        if i not in self._usable:
            self._usable[i] = _in_range_fraction(self.depths[i], self.cfg)
        return self._usable[i]

    def median_depth(self, i):
        d = self.depths[i]
        d = d[(d >= self.cfg.depth_min) & (d <= self.cfg.depth_max)]
        return float(np.median(d)) if len(d) else 0.0

    def information(self, src, tgt, T):
        info = o3d.t.pipelines.odometry.compute_odometry_information_matrix(
            self.rgbd(src).depth, self.rgbd(tgt).depth, self.intr, o3c.Tensor(T),
            self.cfg.information_distance, 1.0, self.cfg.depth_max,
        )
        return info.numpy()


class _FrameToModel:
    """KinectFusion-style tracking against a ray-cast of a TSDF VoxelBlockGrid."""

    def __init__(self, colors, depths, K, cfg: RGBDConfig, dev):
        self.cfg, self.dev = cfg, dev
        self.colors, self.depths = colors, depths
        H, W = depths.shape[1:]
        # Open3D's VoxelBlockGrid ray cast (Model.synthesize_model_frame) bounds each ray by a
        # range map at 1/8 resolution, floor(H/8) x floor(W/8) cells, but reads cell (y//8, x//8)
        # for every pixel: when H or W is not a multiple of 8 (60x80 frames: 60) the last rows or
        # columns read past the map, and rays marched through those garbage ranges ran for minutes
        # or never ended. So the frames are padded at the bottom / right to multiples of 8 (depth 0
        # = no measurement: neither fused nor matched; K unchanged); the buffers are sized once.
        self.H, self.W = H, W
        Hp, Wp = -(-H // _RAYCAST_DOWN) * _RAYCAST_DOWN, -(-W // _RAYCAST_DOWN) * _RAYCAST_DOWN
        self._color_buf = np.zeros((Hp, Wp, 3), np.uint8)
        self._depth_buf = np.zeros((Hp, Wp), np.float32)
        # VoxelBlockGrid integration and ray casting put pixel centres at +0.5.
        intr = o3c.Tensor(opencv_to_colmap_intrinsics(K), o3c.float64, dev)
        self.model = o3d.t.pipelines.slam.Model(cfg.voxel_size, 16, cfg.block_count,
                                                o3c.Tensor(np.eye(4)), dev)
        self.input = o3d.t.pipelines.slam.Frame(Hp, Wp, intr, dev)
        self.ray = o3d.t.pipelines.slam.Frame(Hp, Wp, intr, dev)
        self.criteria = _criteria(cfg.f2m_iterations)

    def _set_input(self, i):
        self._color_buf[:self.H, :self.W] = self.colors[i]
        self._depth_buf[:self.H, :self.W] = self.depths[i]
        c, d = _o3d_images(self._color_buf, self._depth_buf, self.dev)
        self.input.set_data_from_image("depth", d)
        self.input.set_data_from_image("color", c)

    def integrate(self, i, P):
        """Fuse frame i at camera-to-world pose P into the TSDF."""
        self._set_input(i)
        self.model.update_frame_pose(i, o3c.Tensor(P))
        self.model.integrate(self.input, 1.0, self.cfg.depth_max, self.cfg.trunc_voxel_multiplier)

    def register(self, i, P_pred):
        """Register frame i to the model ray-cast at the predicted camera-to-world pose ``P_pred``.

        Returns (P_i camera-to-world, fitness, rmse). ICP starts from the ray-cast camera (it has no
        initial-guess argument), so the model is rendered at the prediction.
        """
        cfg = self.cfg
        self.model.update_frame_pose(i, o3c.Tensor(P_pred))
        for _ in range(2 if cfg.f2m_double_raycast else 1):
            self.model.synthesize_model_frame(self.ray, 1.0, cfg.depth_min, cfg.depth_max,
                                              cfg.trunc_voxel_multiplier, False)
        self._set_input(i)
        try:
            r = self.model.track_frame_to_model(self.input, self.ray, 1.0, cfg.depth_max, cfg.icp_distance,
                                                o3d.t.pipelines.odometry.Method.PointToPlane, self.criteria)
        except RuntimeError as e:  # "Singular 6x6 linear system" on degenerate frames
            raise _TrackingFailure(f"frame-to-model frame {i}: {_o3d_message(e)}") from e
        T = r.transformation.numpy()
        if not np.all(np.isfinite(T)) or r.fitness < cfg.min_fitness:
            raise _TrackingFailure(f"frame-to-model frame {i}: fitness {r.fitness:.2f}")
        return P_pred @ T, float(r.fitness), float(r.inlier_rmse)


def _velocity_prediction(P, i):
    """Constant-velocity camera-to-world prediction of frame i from frames i-1 and i-2."""
    if i >= 2:
        return P[i - 1] @ (np.linalg.inv(P[i - 2]) @ P[i - 1])
    return P[i - 1].copy()


def tracked_runs(tracked) -> list[tuple[int, int]]:
    """Maximal runs of consecutive tracked frames, as (first, last) indices, in order.

    Args:
        tracked: (N,) bool, ``RGBDResult.tracked``.
    """
    t = np.asarray(tracked, bool)
    edges = np.diff(np.concatenate([[0], t.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), (np.flatnonzero(edges == -1) - 1).tolist(), strict=True))


def longest_tracked_run(tracked) -> np.ndarray:
    """(N,) bool mask of the longest run of consecutive tracked frames (the first of equal ones).

    Why: after a frame that could not be tracked, the next one is registered to a keyframe from
    before the gap over a wider baseline, from a constant-velocity guess, and it can converge to a
    wrong pose; every later frame then inherits that offset. Measured on the bench preset's chairs
    (config/bench.yaml, 19 sequences): the 4 with a gap had 6-14 degree median rotation errors, each
    a pair of rigid pieces that were individually within 0.4 degrees of the ground truth; the 15
    without a gap had 0.05-0.87 degrees. So, like COLMAP's largest model, only one piece is kept.
    """
    t = np.asarray(tracked, bool)
    out = np.zeros(len(t), bool)
    runs = tracked_runs(t)
    if runs:
        a, b = max(runs, key=lambda r: r[1] - r[0])
        out[a:b + 1] = True
    return out


def _in_range_fraction(depth, cfg) -> float:
    """Fraction of a frame's pixels with depth in [depth_min, depth_max] (what the trackers use)."""
    return float(((depth >= cfg.depth_min) & (depth <= cfg.depth_max)).mean())


def _frame_usable(depth, cfg):
    return _in_range_fraction(depth, cfg) >= cfg.min_frame_valid_fraction


def track_rgbd(colors, depths, K, cfg: RGBDConfig | None = None, name: str = "sequence") -> RGBDResult:
    """Track the camera through an RGBD sequence.

    Args:
        colors: (N, H, W, 3) uint8 RGB frames.
        depths: (N, H, W) float32 z-depth in metres, 0 = hole (registered to the colour frames).
        K: (3, 3) OpenCV intrinsics (pixel centres at integer coordinates) of the full-size frames.
        cfg: options (defaults: :class:`RGBDConfig`).
        name: sequence name, used in messages.

    Returns:
        :class:`RGBDResult` (world-to-camera poses, metres, world = first camera).

    Raises:
        ValueError: shapes that do not match, all-zero depth, or depth in the wrong units
            (median outside ``cfg.plausible_median_depth``). Tracking failures never raise.
    """
    cfg = cfg or RGBDConfig()
    colors, depths, K = check_rgbd_inputs(colors, depths, K, cfg, name)
    colors, depths, K = _resize(colors, depths, K, cfg.working_scale)
    dev = o3c.Device(DEVICE)
    N = len(depths)
    book = _Bookkeeping(N, cfg.method, cfg, name)
    t0 = time.perf_counter()
    threads = o3d.utility.get_max_threads()
    if cfg.deterministic:
        o3d.utility.set_max_threads(1)
    try:
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            try:
                if cfg.method == "frame_to_model":
                    out = _track_frame_to_model(colors, depths, K, cfg, dev, name, book)
                else:
                    out = _track_hybrid(colors, depths, K, cfg, dev, name, book)
            except RuntimeError as e:  # an Open3D error outside a registration: stop, do not crash
                out = book.stop(f"Open3D error at frame {book.current}: {_o3d_message(e)}")
    finally:
        o3d.utility.set_max_threads(threads)
    out.timings["total"] = time.perf_counter() - t0
    out.timings["seconds_per_frame"] = out.timings["total"] / N
    n_bad = int((~out.tracked).sum())
    log.info("%s: %s tracked %d/%d frames in %.1f s (%s)%s", name, cfg.method, N - n_bad, N,
             out.timings["total"], out.status, f": {out.reason}" if out.reason else "")
    return out


class _Bookkeeping:
    """Per-frame state shared by both trackers: poses, flags, failure counting."""

    def __init__(self, N, method, cfg, name):
        self.P = np.tile(np.eye(4), (N, 1, 1))  # camera-to-world
        self.tracked = np.zeros(N, bool)
        self.tracked[0] = True
        self.fitness = np.full(N, np.nan)
        self.rmse = np.full(N, np.nan)
        self.fitness[0], self.rmse[0] = 1.0, 0.0
        self.used = np.array(["first"] + ["stopped"] * (N - 1), dtype=object)
        self.method, self.cfg, self.name = method, cfg, name
        self.consecutive = 0
        self.failed: list[int] = []
        self.status, self.reason = "ok", ""
        self.current = 0  # frame being processed (for error messages)
        self.deadline = time.perf_counter() + cfg.timeout_s

    def out_of_time(self) -> bool:
        return time.perf_counter() > self.deadline

    def timeout(self):
        return self.stop(f"tracking exceeded RGBDConfig.timeout_s = {self.cfg.timeout_s:g} s at frame {self.current}")

    def success(self, i, P, fit, rmse, used):
        self.P[i], self.fitness[i], self.rmse[i], self.used[i] = P, fit, rmse, used
        self.tracked[i] = True
        self.consecutive = 0

    def failure(self, i, why) -> bool:
        """Predict frame i; return True when the sequence must stop."""
        self.P[i] = _velocity_prediction(self.P, i)
        self.used[i] = "predicted"
        self.failed.append(i)
        self.consecutive += 1
        log.warning("%s: frame %d not tracked (%s); predicted with constant velocity", self.name, i, why)
        if self.consecutive >= self.cfg.max_consecutive_failures:
            self.status = "stopped"
            self.reason = (f"tracking lost at frame {i - self.consecutive + 1}: {self.consecutive} "
                           f"consecutive frames failed (last: {why}); frames from {i + 1} on not tracked")
            # Frames after the stop keep the last prediction but stay flagged untracked.
            self.P[i + 1:] = self.P[i]
            return True
        return False

    def stop(self, why):
        """Stop at the current frame: it and every later frame stay untracked."""
        i = self.current
        self.tracked[i:] = False
        self.used[i:] = "stopped"
        self.P[i:] = self.P[max(i - 1, 0)]
        self.status = "stopped"
        self.reason = f"{why}; frames from {i} on not tracked"
        log.error("%s: %s", self.name, self.reason)
        return self.result()

    def result(self, keyframes=(), loops=(), timings=None):
        if self.status == "ok" and self.failed:
            self.reason = f"{len(self.failed)} frames predicted (not tracked): {self.failed[:20]}"
        R, T = invert_pose(self.P[:, :3, :3], self.P[:, :3, 3])
        return RGBDResult(R=R, T=T, tracked=self.tracked.copy(), fitness=self.fitness, inlier_rmse=self.rmse,
                          method=self.method, methods_used=self.used.astype(str), status=self.status,
                          reason=self.reason, keyframes=list(keyframes), loop_closures=list(loops),
                          timings=timings or {})


def _track_frame_to_model(colors, depths, K, cfg, dev, name, book):
    N = len(depths)
    f2m = _FrameToModel(colors, depths, K, cfg, dev)
    odo = _HybridOdometry(colors, depths, K, cfg, dev) if (cfg.fallback or cfg.f2m_odometry_init) else None
    f2m.integrate(0, book.P[0])
    last_good = 0
    t0 = time.perf_counter()
    for i in tqdm(range(1, N), desc=f"{name}: frame-to-model", disable=not sys.stderr.isatty()):
        book.current = i
        if book.out_of_time():
            return book.timeout()
        if not _frame_usable(depths[i], cfg):
            if book.failure(i, "too few valid depth pixels"):
                break
            continue
        if cfg.predict_motion and book.tracked[i - 1]:
            P_pred = _velocity_prediction(book.P, i)
        else:
            P_pred = book.P[last_good]
        if cfg.f2m_odometry_init:
            with contextlib.suppress(_TrackingFailure):  # on failure the velocity prediction stays
                T, _, _ = odo.register(i, last_good, np.linalg.inv(book.P[last_good]) @ P_pred)
                P_pred = book.P[last_good] @ T
        try:
            P_i, fit, rmse = f2m.register(i, P_pred)
            book.success(i, P_i, fit, rmse, "frame_to_model")
        except _TrackingFailure as e:
            why = str(e)
            try:  # fall back to colour+depth odometry against the last good frame
                if not cfg.fallback:
                    raise
                T, fit, rmse = odo.register(i, last_good, np.linalg.inv(book.P[last_good]) @ P_pred)
                book.success(i, book.P[last_good] @ T, fit, rmse, "hybrid")
            except _TrackingFailure as e2:
                if book.failure(i, why if e2 is e else f"{why}; {e2}"):
                    break
                continue
        f2m.integrate(i, book.P[i])
        last_good = i
    return book.result(timings={"tracking": time.perf_counter() - t0})


def _first_step_guess(odo, depths, cfg, name) -> np.ndarray:
    """Initial guess (4, 4) of frame 1 in frame 0's camera frame for the hybrid tracker.

    A step has the previous step's motion as its guess (constant velocity); the first has none and
    starts at the identity. Frame 1 is registered from the identity, frame 2 against frame 1 from
    that step, and frame 1 again from the step 1 -> 2; the start with the lower inlier RMSE wins
    (the identity when anything fails: the main loop then reports it as usual).
    """
    eye = np.eye(4)
    if not cfg.first_step_retry or len(depths) < 3 or not all(_frame_usable(depths[i], cfg) for i in range(3)):
        return eye
    try:
        T10, _, rmse_eye = odo.register(1, 0, eye)
        T21, _, _ = odo.register(2, 1, T10)
        T10b, _, rmse_b = odo.register(1, 0, T21)
    except _TrackingFailure:
        return eye
    if rmse_b < rmse_eye:
        moved = _rot_angle_deg(np.linalg.inv(T10) @ T10b)
        log.info("%s: frame 1 registered again from the step 1 -> 2: inlier RMSE %.4f -> %.4f, "
                 "pose moved %.2f deg", name, rmse_eye, rmse_b, moved)
        return T21
    return eye


def _track_hybrid(colors, depths, K, cfg, dev, name, book):
    N = len(depths)
    odo = _HybridOdometry(colors, depths, K, cfg, dev)
    first_guess = _first_step_guess(odo, depths, cfg, name)
    f2m = None  # created lazily for the fallback
    keyframes = [0]
    edges = []  # (src, tgt, T_src_to_tgt, information, uncertain)
    t0 = time.perf_counter()
    for i in tqdm(range(1, N), desc=f"{name}: hybrid odometry", disable=not sys.stderr.isatty()):
        book.current = i
        if book.out_of_time():
            return book.timeout()
        kf = keyframes[-1]
        if not _frame_usable(depths[i], cfg):
            if book.failure(i, "too few valid depth pixels"):
                break
            continue
        P_pred = _velocity_prediction(book.P, i) if book.tracked[i - 1] else book.P[kf]
        if i == 1:
            P_pred = book.P[0] @ first_guess
        try:
            T, fit, rmse = odo.register(i, kf, np.linalg.inv(book.P[kf]) @ P_pred)
            book.success(i, book.P[kf] @ T, fit, rmse, "hybrid")
            edges.append((i, kf, T, odo.information(i, kf, T), False))
        except _TrackingFailure as e:
            why = str(e)
            ok = False
            if cfg.fallback:
                try:  # fall back to ICP against a TSDF of the frames tracked so far
                    if f2m is None:
                        f2m = _FrameToModel(colors, depths, K, cfg, dev)
                        for j in np.flatnonzero(book.tracked[:i]):
                            f2m.integrate(int(j), book.P[j])
                    P_i, fit, rmse = f2m.register(i, P_pred)
                    book.success(i, P_i, fit, rmse, "frame_to_model")
                    T = np.linalg.inv(book.P[kf]) @ P_i
                    edges.append((i, kf, T, odo.information(i, kf, T), False))
                    ok = True
                except _TrackingFailure as e2:
                    why = f"{why}; {e2}"
            if not ok:
                if book.failure(i, why):
                    break
                continue
        if f2m is not None:
            f2m.integrate(i, book.P[i])
        rel = np.linalg.inv(book.P[kf]) @ book.P[i]
        if (_rot_angle_deg(rel) > cfg.keyframe_angle_deg
                or np.linalg.norm(rel[:3, 3]) > cfg.keyframe_translation
                or book.fitness[i] < cfg.keyframe_min_fitness):
            keyframes.append(i)
    t_track = time.perf_counter() - t0

    t1 = time.perf_counter()
    loops = []
    if cfg.loop_closure:
        loops = _loop_closures(odo, book, keyframes, edges, cfg)
    kept_loops = _optimize_pose_graph(book, edges, cfg) if loops else []
    timings = {"tracking": t_track, "pose_graph": time.perf_counter() - t1}
    return book.result(keyframes=keyframes, loops=kept_loops, timings=timings)


def _loop_closures(odo, book, keyframes, edges, cfg):
    """Register non-consecutive keyframe pairs that look at the same region; append uncertain edges."""
    loops = []
    P = book.P
    kfs = [k for k in keyframes if book.tracked[k]]
    # Cumulative travel along the keyframe chain, in degrees of view change.
    travel = [0.0]
    for k0, k1 in zip(kfs[:-1], kfs[1:], strict=True):
        step = np.linalg.inv(P[k0]) @ P[k1]
        z = max(odo.median_depth(k0), 1e-3)
        travel.append(travel[-1] + _rot_angle_deg(step) + float(np.degrees(np.linalg.norm(step[:3, 3]) / z)))
    for a_i, a in enumerate(kfs):
        for b_i in range(a_i + cfg.loop_min_gap, len(kfs)):
            b = kfs[b_i]
            if book.out_of_time():  # keep the odometry poses and the loops found so far
                log.warning("%s: RGBDConfig.timeout_s reached: loop-closure search cut short", book.name)
                return loops
            if travel[b_i] - travel[a_i] < cfg.loop_min_travel_deg:
                continue
            rel = np.linalg.inv(P[a]) @ P[b]  # b's camera in a's frame
            max_dist = cfg.loop_max_distance * odo.median_depth(a)
            if _rot_angle_deg(rel) > cfg.loop_max_angle_deg or np.linalg.norm(rel[:3, 3]) > max_dist:
                continue
            try:
                T, fit, _ = odo.register(b, a, rel)
            except _TrackingFailure:
                continue
            if fit < cfg.loop_min_fitness:
                continue
            edges.append((b, a, T, odo.information(b, a, T), True))
            loops.append((a, b))
    return loops


def _optimize_pose_graph(book, edges, cfg):
    """Optimize camera-to-world poses over all tracked frames; returns the surviving loop edges."""
    reg = o3d.pipelines.registration
    idx = np.flatnonzero(book.tracked)
    node_of = {int(f): n for n, f in enumerate(idx)}
    graph = reg.PoseGraph()
    for f in idx:
        graph.nodes.append(reg.PoseGraphNode(book.P[f]))
    kept_edges = [e for e in edges if e[0] in node_of and e[1] in node_of]
    for s, t, T, info, unc in kept_edges:
        graph.edges.append(reg.PoseGraphEdge(node_of[s], node_of[t], T, info, uncertain=unc))
    option = reg.GlobalOptimizationOption(max_correspondence_distance=cfg.information_distance,
                                          edge_prune_threshold=cfg.pose_graph_edge_prune,
                                          preference_loop_closure=1.0, reference_node=0)
    reg.global_optimization(graph, reg.GlobalOptimizationLevenbergMarquardt(),
                            reg.GlobalOptimizationConvergenceCriteria(), option)
    for n, f in enumerate(idx):
        book.P[f] = np.asarray(graph.nodes[n].pose)
    # Re-anchor so that frame 0 stays the world frame.
    book.P = np.linalg.inv(book.P[0]) @ book.P
    survivors = {(int(idx[e.target_node_id]), int(idx[e.source_node_id])) for e in graph.edges if e.uncertain}
    return sorted(survivors)


def pose_errors(R, T, R_ref, T_ref, mask=None, with_scale: bool = False, axis_length: float | None = None):
    """Rotation and camera-centre errors after the best rigid (or similarity) alignment.

    The alignment is fitted on camera centres *and* on points one ``axis_length`` along each camera
    axis (C + L r_k for the rows r_k of R): fitted on centres alone (``align_poses_sim3``), the
    rotation about a nearly straight or planar camera path is unconstrained (7-Scenes frames 0-149:
    6.5 deg of "error" from the alignment alone, against 0.9 deg with the axes).

    Args:
        R, R_ref: (N, 3, 3); T, T_ref: (N, 3) world-to-camera poses.
        mask: optional (N,) bool frames to fit and score (e.g. ``tracked``).
        with_scale: similarity alignment (SfM) instead of rigid (metric RGBD).
        axis_length: L in the reference's units (default: the reference path's RMS radius, at least
            the mean camera step); 0 fits on centres only (``align_poses_sim3``).

    Returns:
        dict: ``rot_med_deg``, ``rot_mean_deg``, ``centre_med``, ``centre_mean`` (reference units),
        ``rot_deg`` (n,), ``centre`` (n,), the centres-only figures ``*_centres_only``, and the fit
        ``s``, ``R_a``, ``t`` (``X_ref = s R_a X_est + t`` maps estimated world points to the reference).
    """
    R, T, R_ref, T_ref = (np.asarray(a, np.float64) for a in (R, T, R_ref, T_ref))
    m = np.ones(len(R), bool) if mask is None else np.asarray(mask, bool)
    R, T, R_ref, T_ref = R[m], T[m], R_ref[m], T_ref[m]
    out = {}
    a0 = align_poses_sim3(R, T, R_ref, T_ref, with_scale=with_scale)
    out.update({f"{k}_centres_only": v for k, v in _errors(a0["R"], a0["T"], R_ref, T_ref).items()
                if k.endswith(("med_deg", "med"))})
    al = align_poses_axes(R, T, R_ref, T_ref, with_scale=with_scale, axis_length=axis_length)
    out.update(_errors(al["R"], al["T"], R_ref, T_ref))
    out.update({"s": float(al["s"]), "R_a": al["R_a"], "t": al["t"], "axis_length": al["axis_length"]})
    return out


def _errors(R, T, R_ref, T_ref):
    er = np.degrees(geodesic_angle(R, R_ref))
    ec = np.linalg.norm(camera_centre(R, T) - camera_centre(R_ref, T_ref), axis=-1)
    return {"rot_med_deg": float(np.median(er)), "rot_mean_deg": float(np.mean(er)),
            "centre_med": float(np.median(ec)), "centre_mean": float(np.mean(ec)),
            "rot_deg": er, "centre": ec}
