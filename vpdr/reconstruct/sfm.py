"""Structure from motion for one RGB sequence with COLMAP (pycolmap 4.2.1, CPU).

Pipeline: SIFT with one camera for the whole sequence (``CameraMode.SINGLE``; known intrinsics are
fixed, else COLMAP estimates them), matching suited to walk-around videos (a sequential window with
quadratic overlap plus loop-closing pairs between the first and last frames of the circle, or
exhaustive for short sequences), then COLMAP's global (GLOMAP) or incremental mapper. When COLMAP
returns several models the largest is kept and the others' sizes are recorded.

COLMAP runs in a child process (``python -m vpdr.reconstruct.sfm JOB.json``): some of its failures
are process aborts (SIGABRT) rather than exceptions, and they must become a failed sequence with a
reason, not a dead workflow. COLMAP's own log (glog) goes to ``log_path``.

Never enable loop detection, vocabulary-tree matching or the ONNX feature types here: on these
machines they abort the process (they download files at run time).

Conventions: poses are world-to-camera, OpenCV axes; ``K`` uses OpenCV pixel centres (COLMAP's
+0.5 is converted at the boundary); translations are in arbitrary "SfM units".
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vpdr.config import from_dict, to_dict

# The COLMAP child process (`python -m vpdr.reconstruct.sfm`) imports this module: it must stay
# free of vpdr.geometry / vpdr.io, which import torch (3-8 s per sequence on these machines). The
# parent-side functions import them where they are used.

log = logging.getLogger(__name__)

MAPPERS = ("global", "incremental")
MATCHINGS = ("auto", "sequential", "exhaustive")
CAMERA_MODELS = ("SIMPLE_RADIAL", "PINHOLE", "SIMPLE_PINHOLE", "RADIAL")
OBJECT_MASKS = ("auto", "on", "off")


@dataclass
class SfMConfig:
    """Options of :func:`run_sfm`."""

    # Camera model COLMAP estimates when no intrinsics are given (with known K it is always a fixed
    # PINHOLE). SIMPLE_PINHOLE (one focal, square pixels) keeps K a complete description of the
    # camera; with SIMPLE_RADIAL/RADIAL the distortion is only in SfMResult.camera_params and the
    # frames would need undistorting. On templeSR with estimated intrinsics: SIMPLE_PINHOLE and
    # SIMPLE_RADIAL 0.83 deg median rotation error; PINHOLE 0.52 deg but fx/fy off by 6%.
    camera_model: str = "SIMPLE_PINHOLE"
    # Refine known intrinsics in bundle adjustment (False: keep the calibration fixed).
    refine_known_intrinsics: bool = False
    # "auto": exhaustive below `exhaustive_below` frames, else sequential + loop closure.
    matching: str = "auto"
    exhaustive_below: int = 30
    # Sequential window: each frame is matched with the next `overlap` frames, and with frames
    # 2^k ahead (k = 0.. log2(overlap)) when quadratic_overlap (COLMAP's scheme).
    overlap: int = 10
    quadratic_overlap: bool = True
    # Loop-closing pairs: the first `loop_overlap` frames against the last `loop_overlap` (a
    # walk-around video ends where it started). Pairs that do not overlap just fail verification.
    loop_closure: bool = True
    loop_overlap: int = 5
    # SIFT
    max_num_features: int = 8192
    max_image_size: int = -1  # -1: full working resolution
    sift_peak_threshold: float = 0.02 / 3  # COLMAP's default; lower finds more features on weak texture
    sift_upright: bool = False  # one orientation per feature (rolls stay small in a walk-around)
    domain_size_pooling: bool = False  # DSP-SIFT descriptors (COLMAP: better matches, slower)
    guided_matching: bool = False  # re-match under the verified two-view geometry (more inliers)
    # Mapper: "global" (GLOMAP) or "incremental". Global by measurement on templeSR (real photos,
    # 22.5 deg apart): see notes in run_sfm's docstring.
    mapper: str = "global"
    # Incremental mapper options relaxed for sparse rings (COLMAP defaults: 30, 0.25, True).
    abs_pose_min_num_inliers: int = 15
    abs_pose_min_inlier_ratio: float = 0.1
    ignore_two_view_tracks: bool = False
    # Two-view verification: minimum inliers for an image pair to count.
    min_num_inliers: int = 15
    # Reproducibility: COLMAP's PRNG seed, and its thread count (the rule's `threads:`), which
    # reaches the num_threads of SIFT extraction, matching and the incremental mapper.
    seed: int = 0
    threads: int = 1
    # Run the global mapper single-threaded even when threads > 1: its multi-threaded solvers sum
    # in a varying order (poses differed by 1e-15 between two runs with 2 threads on templeSR).
    # Extraction, matching and the incremental mapper are bit-identical with 2 threads (images are
    # registered in the database in name order before the threaded extraction).
    deterministic_mapping: bool = True
    # Child-process wall-clock limit.
    timeout_s: float = 3600.0
    # Failure checks (no ground truth needed): the sequence is reported "failed" when fewer than
    # this fraction of frames registered, when too few 3D points are seen per registered image
    # (good >= 21, garbage <= 8.3, FACTS.md), or when the model breaks the link the images show
    # between two consecutive registered frames: the 3D points both see, over the matches COLMAP
    # verified between them (`link_ratio`, min over consecutive pairs). Measured (2026-12-15): good
    # models 0.66-0.81 (synthetic car, 41-46 frames), 0.28 (a weakly textured one, 0.6 deg), 0.70
    # (real hand-held RedKitchen video); models 14-123 deg wrong 0.00-0.12 (weakly textured
    # synthetic cars with estimated intrinsics). The camera-step ratio (largest / median step)
    # only guards against gross jumps by default: good real models reach 2.54 (hand-held
    # RedKitchen video; its reference path 5.3: people do not walk evenly) and 5.0 (templeSR photo
    # ring), and it missed a 14 deg wrong model (1.06); but wrong models whose rotations are right
    # and whose camera centres collapsed (43-47 deg error after Sim(3), every relative rotation
    # within 8 deg, link ratio 0.24-0.33) have 26 and 287 (weakly textured cars re-rendered with a
    # turned room, 2026-12-15, benchmarks/bench_sfm_checks.py).
    min_registered_fraction: float = 0.5  # registered / input frames
    min_points_per_image: float = 15.0  # mean 3D points seen per registered image
    min_link_ratio: float = 0.2  # weakest consecutive pair: shared 3D points / verified matches
    max_step_ratio: float = 20.0  # largest / median camera step (e.g. 1.5 for an even capture)
    # Object videos aim at the object: fail a model whose cameras' axes miss the point they all pass
    # nearest by more than this median angle (:func:`aim_angle`; .inf = off). Not applied when that
    # point lies behind most cameras (median >= 90 deg: a room scan, which aims at nothing). Measured
    # (bench_sfm_checks.py, 2026-12-20, the ladder on): good models 0.3-2.5 deg (48 weakly textured
    # and 4 default cars; turntables ~0; the Middlebury temple ring's reference poses 0.6), wrong
    # models that passed every other check 5.7-111 deg but for two 5-6 deg wrong ones at 2.1-2.2:
    # wrong models passing 3 -> 0, 3 -> 0 and 6 -> 2 on seeds 0-15, 16-31 and 32-47 (the limit was
    # chosen on the first 32), no good model lost. How far hand-held phone videos stray from the
    # object has not been measured: an off-centre capture may need a higher limit.
    max_aim_deg: float = 5.0
    # At a break (a consecutive pair under min_link_ratio), keep the longest unbroken run of
    # registered frames (the others unregistered) instead of failing the sequence; the registered
    # fraction checks then decide. Off by default: on 16 weakly textured cars (bench_sfm_checks.py,
    # 2026-12-15) it saved 4 good models (1.4-1.6 deg median, one end frame 4-49 deg off) but let 2
    # wrong ones through the quality gate's registered fraction (11/12 frames 40 deg wrong, 11/13
    # 7 deg): a run without a weak link is not necessarily right.
    split_at_breaks: bool = False
    # A break within this many registered frames of either end of the path trims the frames beyond
    # it (unregistered, named in ``SfMResult.trimmed``) instead of failing the sequence; a break
    # further in still fails it (or is cut with split_at_breaks). 0 = off, the default: on the 16
    # weakly textured cars (bench_sfm_checks.py --trim-end-frames 2, 2026-12-20) 2 trimmed 1-2
    # frames of 4 models: 2 good ones kept (1.4 and 0.6 deg median), but 2 wrong ones passed the
    # gate (40 deg, 11/12 frames; 7 deg, 11/13): an end frame's break is as often a sign of a wrong
    # model as a bad frame.
    trim_end_frames: int = 0
    # Fallback ladder: when a model fails a check, :func:`run_sfm` retries by itself with each
    # recipe in turn (a mapping of the options above to change, e.g. ``{mapper: incremental}``),
    # keeps the first model that passes every check and records every attempt. [] = no retries.
    # Default by measurement (benchmarks/bench_sfm_checks.py --seeds 16, 2026-12-20, estimated
    # intrinsics): COLMAP's incremental mapper with guided matching registers fewer frames than
    # the global one but its models were right (0.7-1.7 deg median) on 5 of the 10 weakly
    # textured cars the global model failed. A ladder only acts on failed models: the wrong ones
    # that pass the other checks are the aim check's (max_aim_deg).
    # Turntable videos (camera still, the object turning): "auto" detects them (at least
    # `turntable_static_fraction` of the pixels still in 90% of the frames; a walk-around has
    # almost none) and hands COLMAP masks of the moving object, so that the poses are relative to
    # the object, not the room; "off" never masks, "on" always does (vpdr.reconstruct.masks).
    object_masks: str = "auto"
    turntable_static_fraction: float = 0.25
    mask_threshold: float = 12.0  # grey levels: a pixel moves where it differs more from the median
    mask_dilate_px: int = 3
    ladder: list[dict] = field(default_factory=lambda: [{"mapper": "incremental", "guided_matching": True}])


@dataclass
class SfMResult:
    """Cameras and sparse points of one sequence (all N input frames, in input order).

    Attributes:
        image_names: (N,) file names of the input frames, sorted.
        R: (N, 3, 3) world-to-camera rotations; NaN for unregistered frames.
        T: (N, 3) world-to-camera translations (SfM units); NaN for unregistered frames.
        registered: (N,) bool.
        K: (3, 3) intrinsics, OpenCV pixel centres (the fixed input K, or COLMAP's estimate);
            NaN if nothing registered.
        camera_model: COLMAP camera model name; camera_params: its parameters (COLMAP's +0.5
            pixel-centre convention), e.g. SIMPLE_RADIAL (f, cx, cy, k).
        points3D: (P, 3) float64 sparse points (SfM units); points3D_rgb: (P, 3) uint8.
        n_points3D: (N,) int, 3D points observed in each image (0 when unregistered).
        mean_reprojection_error: pixels (NaN if nothing registered).
        n_models: number of models COLMAP returned; other_model_sizes: registered images of the
            models that were not kept (largest first).
        mapper, matching: what was used; n_pairs: image pairs matched.
        step_ratio: largest / median consecutive camera-centre step (per source-frame index).
        points_per_image: mean of n_points3D over registered images.
        link_shared, link_inliers: (k - 1,) for each pair of consecutive registered frames, the
            3D points both see and the matches COLMAP verified between them (0 = pair not matched).
        link_ratio: min of link_shared / link_inliers over the pairs with at least
            ``min_num_inliers`` verified matches (NaN when there is none); weakest_link: the image
            names of that pair.
        breaks: image-name pairs where the model broke and was cut (``split_at_breaks``, or a
            break near an end: ``trim_end_frames``); the frames outside the kept run are
            unregistered (the link arrays cover the kept run).
        trimmed: image names of the frames cut off an end of the path (``trim_end_frames``).
        status: "ok" or "failed"; reason: why it failed ("" when ok).
        timings: seconds of "extraction", "matching", "mapping" (child process wall clock).
        log: COLMAP's log text.
        model_dir: folder of the kept COLMAP model (binary format), "" when there is none.
        attempts: one dict per COLMAP run of the fallback ladder, in order (``recipe`` as text and
            its ``options``, ``time_s``, ``registered`` / ``n_frames``, ``link_ratio``,
            ``points_per_image``, ``step_ratio``, ``status``, ``reason``); the result is the first
            attempt that passed, else the first attempt (its reason); recipe: the kept attempt's
            recipe as text ("default" for the first one; "" when every attempt failed).
        aim_deg: :func:`aim_angle` of the registered cameras (deg).
        masks: "" when COLMAP saw whole frames, else why it saw the moving object only (e.g.
            ``turntable: 81% of the pixels still``).
    """

    image_names: list[str]
    R: np.ndarray
    T: np.ndarray
    registered: np.ndarray
    K: np.ndarray
    camera_model: str
    camera_params: np.ndarray
    points3D: np.ndarray
    points3D_rgb: np.ndarray
    n_points3D: np.ndarray
    mean_reprojection_error: float
    n_models: int
    other_model_sizes: list[int]
    mapper: str
    matching: str
    n_pairs: int
    step_ratio: float
    points_per_image: float
    status: str
    reason: str
    timings: dict = field(default_factory=dict)
    log: str = ""
    model_dir: str = ""
    link_shared: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    link_inliers: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    link_ratio: float = float("nan")
    weakest_link: tuple[str, str] = ("", "")
    breaks: list = field(default_factory=list)
    trimmed: list = field(default_factory=list)
    attempts: list = field(default_factory=list)
    recipe: str = ""
    masks: str = ""
    aim_deg: float = float("nan")

    @property
    def registered_fraction(self) -> float:
        return float(np.mean(self.registered)) if len(self.registered) else 0.0

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def _check_config(cfg: SfMConfig) -> None:
    if cfg.mapper not in MAPPERS:
        raise ValueError(f"SfMConfig.mapper: expected one of {MAPPERS}, got {cfg.mapper!r}")
    if cfg.matching not in MATCHINGS:
        raise ValueError(f"SfMConfig.matching: expected one of {MATCHINGS}, got {cfg.matching!r}")
    if cfg.camera_model not in CAMERA_MODELS:
        raise ValueError(f"SfMConfig.camera_model: expected one of {CAMERA_MODELS}, got {cfg.camera_model!r}")
    if cfg.threads < 1:
        raise ValueError(f"SfMConfig.threads: expected >= 1, got {cfg.threads}")
    if cfg.overlap < 1:
        raise ValueError(f"SfMConfig.overlap: expected >= 1, got {cfg.overlap}")
    if cfg.trim_end_frames < 0:
        raise ValueError(f"SfMConfig.trim_end_frames: expected >= 0 (0 = off), got {cfg.trim_end_frames}")
    if cfg.object_masks not in OBJECT_MASKS:
        raise ValueError(f"SfMConfig.object_masks: expected one of {OBJECT_MASKS}, got {cfg.object_masks!r}")
    if not isinstance(cfg.ladder, (list, tuple)):
        raise ValueError(f"SfMConfig.ladder: expected a list of option mappings, got {cfg.ladder!r}")
    for k, recipe in enumerate(cfg.ladder):
        if not isinstance(recipe, dict) or not recipe:
            raise ValueError(f"SfMConfig.ladder[{k}]: expected a non-empty mapping of SfM options, got {recipe!r}")
        if "ladder" in recipe:
            raise ValueError(f"SfMConfig.ladder[{k}]: a recipe cannot hold a ladder of its own")
        _check_config(_recipe_config(cfg, recipe, f"sfm.ladder[{k}]"))


def _recipe_config(cfg: SfMConfig, recipe: dict, where: str = "sfm.ladder") -> SfMConfig:
    """``cfg`` with the options of one ladder recipe changed (and no ladder of its own); an unknown
    option is a ValueError naming ``where.key``."""
    return from_dict(SfMConfig, {**to_dict(cfg), **recipe, "ladder": []}, where)


def recipe_name(recipe: dict) -> str:
    """A ladder recipe as text: ``default`` for no change, else ``key=value,...`` in the given order."""
    return ",".join(f"{k}={v}" for k, v in recipe.items()) or "default"


def sequential_pairs(n: int, overlap: int, quadratic: bool, loop_closure: bool, loop_overlap: int):
    """Image index pairs (i, j), i < j, for a video: a sliding window plus loop-closing pairs.

    Args:
        n: number of frames.
        overlap: each frame is paired with the next ``overlap`` frames.
        quadratic: also pair frame i with i + 2^k for 2^k <= n (COLMAP's quadratic overlap),
            which links frames far apart in index.
        loop_closure: pair the first ``loop_overlap`` frames with the last ``loop_overlap``.

    Returns:
        sorted list of (i, j) tuples without duplicates.
    """
    pairs = set()
    for i in range(n):
        for d in range(1, overlap + 1):
            if i + d < n:
                pairs.add((i, i + d))
        if quadratic:
            d = 1
            while i + d < n:
                pairs.add((i, i + d))
                d *= 2
    if loop_closure and n > 2:
        k = min(loop_overlap, n // 2)
        for i in range(k):
            for j in range(n - k, n):
                if i < j:
                    pairs.add((i, j))
    return sorted(pairs)


def _step_ratio(R: np.ndarray, T: np.ndarray, registered: np.ndarray, source_frames: np.ndarray) -> float:
    """Largest / median step between consecutive registered camera centres, per source frame."""
    from vpdr.geometry.transform import camera_centre

    idx = np.flatnonzero(registered)
    if len(idx) < 3:
        return float("nan")
    C = camera_centre(R[idx], T[idx])
    gaps = np.diff(source_frames[idx]).astype(np.float64)
    steps = np.linalg.norm(np.diff(C, axis=0), axis=1) / np.maximum(gaps, 1.0)
    med = np.median(steps)
    return float(steps.max() / med) if med > 0 else float("inf")


def aim_angle(R: np.ndarray, T: np.ndarray, registered: np.ndarray) -> float:
    """Median angle (deg) between each registered camera's optical axis and its direction to the
    point nearest every optical axis (least squares): how well the cameras aim at one point.

    A walk-around aims at the object: the generator's videos 0.6-2.2 deg, the Middlebury temple ring
    0.6; a room scan has no such point (7-Scenes RedKitchen: 164, the point lies behind the cameras).
    Written by hand: a small linear solve, sum_i (I - d_i d_i^T) (p - c_i) = 0.

    Args:
        R: (N, 3, 3), T: (N, 3) world-to-camera; registered: (N,) bool. NaN below 3 cameras.
    """
    from vpdr.geometry.transform import camera_centre

    idx = np.flatnonzero(registered)
    if len(idx) < 3:
        return float("nan")
    C, D = camera_centre(R[idx], T[idx]), R[idx, 2]  # row 3 of R: the optical axis in the world
    P = np.eye(3)[None] - D[:, :, None] * D[:, None, :]  # projectors orthogonal to each axis
    try:
        p = np.linalg.solve(P.sum(0), np.einsum("nij,nj->i", P, C))
    except np.linalg.LinAlgError:  # all axes parallel
        return float("nan")
    v = p - C
    v /= np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)
    return float(np.degrees(np.median(np.arccos(np.clip((v * D).sum(1), -1.0, 1.0)))))


def link_ratio(shared: np.ndarray, inliers: np.ndarray, min_inliers: int) -> tuple[float, int]:
    """Weakest link of a model between consecutive registered frames, and its pair index.

    Args:
        shared: (P,) 3D points seen by both frames of each consecutive registered pair.
        inliers: (P,) matches COLMAP verified between the two frames (two-view geometry inliers).
        min_inliers: pairs with fewer verified matches carry no evidence and are skipped.

    Returns:
        (min over the counted pairs of shared / inliers, index of that pair); (NaN, -1) when no
        pair counts. Two frames the images tie together by many verified matches but which share
        few 3D points were placed inconsistently with those matches: the model broke there.
    """
    shared, inliers = np.asarray(shared, np.float64), np.asarray(inliers, np.float64)
    use = np.flatnonzero(inliers >= max(min_inliers, 1))
    if not len(use):
        return float("nan"), -1
    r = shared[use] / inliers[use]
    k = int(np.argmin(r))
    return float(r[k]), int(use[k])


def longest_unbroken_run(shared: np.ndarray, inliers: np.ndarray, min_inliers: int,
                         min_ratio: float) -> tuple[int, int, np.ndarray]:
    """The longest run of consecutive registered frames with no break between them.

    Args:
        shared, inliers: (P,) per consecutive registered pair, as in :func:`link_ratio`.
        min_inliers: pairs with fewer verified matches are no evidence of a break.
        min_ratio: a pair whose shared / inliers is below this is a break.

    Returns:
        (start, stop): the run is registered frames ``start .. stop - 1`` (indices among the P + 1
        registered frames; the earliest of equally long runs), and the (B,) indices of the break pairs.
    """
    shared, inliers = np.asarray(shared, np.float64), np.asarray(inliers, np.float64)
    ok = inliers >= max(min_inliers, 1)
    brk = np.flatnonzero(ok & (shared < min_ratio * np.maximum(inliers, 1)))
    edges = np.concatenate([[0], brk + 1, [len(shared) + 1]])
    k = int(np.argmax(np.diff(edges)))
    return int(edges[k]), int(edges[k + 1]), brk


def _diagnose(res: dict, cfg: SfMConfig, log_text: str) -> str:
    """The reason a reconstruction is unusable, or "" (checks that need no ground truth)."""
    n = len(res["registered"])
    k = int(res["registered"].sum())
    reasons = []
    if k < max(3, cfg.min_registered_fraction * n):
        r = f"registered only {k} of {n} frames (< {cfg.min_registered_fraction:.0%})"
        if "No good initial image pair found" in log_text:
            r += "; COLMAP found no good initial image pair (too little texture or overlap)"
        reasons.append(r)
    if k >= 3 and not res["step_ratio"] <= cfg.max_step_ratio:
        reasons.append(f"camera path jumps: largest/median consecutive camera step = {res['step_ratio']:.2f} "
                       f"(> {cfg.max_step_ratio}), likely a wrong model")
    lr = res.get("link_ratio", float("nan"))
    if k >= 3 and np.isfinite(lr) and lr < cfg.min_link_ratio:
        a, b = res.get("weakest_link", ("?", "?"))
        reasons.append(f"the model breaks between frames {a} and {b}: they share {lr:.0%} as many 3D points "
                       f"as verified matches (< {cfg.min_link_ratio:.0%}), likely a wrong model")
    aim = res.get("aim_deg", float("nan"))
    if k >= 3 and cfg.max_aim_deg < aim < 90.0:  # NaN (all axes parallel) is not judged
        reasons.append(f"the cameras do not aim at one object: median {aim:.1f} deg between a camera's axis "
                       f"and the point all axes pass nearest (> {cfg.max_aim_deg:g}), likely a wrong model")
    if k >= 1 and not res["points_per_image"] >= cfg.min_points_per_image:
        reasons.append(f"only {res['points_per_image']:.1f} 3D points per registered image "
                       f"(< {cfg.min_points_per_image}), too little texture")
    return "; ".join(reasons)


def run_sfm(image_dir, work_dir, K: np.ndarray | None, cfg: SfMConfig | None = None, log_path=None,
            source_frames: np.ndarray | None = None) -> SfMResult:
    """Reconstruct the cameras of the frames in ``image_dir`` with COLMAP.

    Mapper default: on Middlebury templeSR (16 real photos 22.5 deg apart, fixed intrinsics)
    the global mapper registered 16/16, COLMAP's default incremental mapper 13/16; the relaxed
    incremental options in :class:`SfMConfig` also reach 16/16.

    Fallback ladder: when the model fails a check (or COLMAP fails), COLMAP runs again with each
    recipe of ``cfg.ladder`` in turn, in ``work_dir/attempt<k>``, until a model passes every check;
    ``SfMResult.attempts`` records every run.

    Args:
        image_dir: folder of frames (png/jpg, sorted by name = temporal order), all the same size.
        work_dir: scratch folder for COLMAP's database and models (created; old contents replaced;
            the ladder's attempts go to ``attempt1``, ``attempt2``, ... inside it).
        K: (3, 3) known intrinsics in OpenCV convention (kept fixed), or None to estimate them.
        cfg: options.
        log_path: file that COLMAP's log is appended to (default ``work_dir/colmap.log``).
        source_frames: (N,) source frame numbers of the frames (for the camera-step check when
            frames are unevenly spaced); default 0..N-1.

    Returns:
        :class:`SfMResult`. COLMAP failures (no model, abort, timeout, garbage model) give
        ``status == "failed"`` with a ``reason``; they never raise.

    Raises:
        ValueError for invalid input: missing folder, fewer than 2 frames, bad K or config.
    """
    from vpdr.io.sequence import list_frames

    cfg = cfg or SfMConfig()
    _check_config(cfg)
    image_dir = Path(image_dir)
    if not image_dir.is_dir():
        raise ValueError(f"{image_dir}: image folder does not exist (extract the frames first)")
    frames = list_frames(image_dir)
    if len(frames) < 2:
        raise ValueError(f"{image_dir}: {len(frames)} frame(s); SfM needs at least 2 (check the video or "
                         "lower the stride)")
    names = [p.name for p in frames]
    n = len(names)
    if K is not None:
        K = np.asarray(K, dtype=np.float64)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise ValueError(f"K: expected a finite (3, 3) intrinsics matrix with positive focals, got {K}")
    if source_frames is None:
        source_frames = np.arange(n)
    source_frames = np.asarray(source_frames)
    if source_frames.shape != (n,):
        raise ValueError(f"source_frames: expected shape ({n},), got {source_frames.shape}")

    work_dir = Path(work_dir)
    work_dir.mkdir(parents=True, exist_ok=True)
    log_path = Path(log_path) if log_path is not None else work_dir / "colmap.log"
    log_path.parent.mkdir(parents=True, exist_ok=True)
    for old in work_dir.glob("attempt[0-9]*"):  # a previous run's retries must not look current
        shutil.rmtree(old, ignore_errors=True)
    mask_dir, masks_note = _object_masks(image_dir, frames, work_dir, cfg)
    recipes = [{}] + [dict(r) for r in cfg.ladder]
    attempts, first = [], None
    for k, recipe in enumerate(recipes):
        cfg_k = _recipe_config(cfg, recipe)
        if k:
            log.warning("SfM on %s: attempt %d of %d failed (%s); retrying with %s", image_dir, k, len(recipes),
                        attempts[-1]["reason"], recipe_name(recipe))
            with open(log_path, "a") as logf:
                logf.write(f"\n### vpdr: SfM attempt {k + 1} of {len(recipes)}: {recipe_name(recipe)}\n")
        # each attempt in its own folder: the kept model's folder (model_dir) stays valid
        res = _run_attempt(image_dir, names, work_dir / f"attempt{k}" if k else work_dir, K, cfg_k, log_path,
                           source_frames, mask_dir)
        attempts.append({
            "recipe": recipe_name(recipe), "options": recipe, "time_s": float(res.timings.get("total", np.nan)),
            "registered": int(res.registered.sum()), "n_frames": n, "link_ratio": float(res.link_ratio),
            "points_per_image": float(res.points_per_image), "step_ratio": float(res.step_ratio),
            "aim_deg": float(res.aim_deg),
            "status": res.status, "reason": res.reason})
        first = first or res
        if res.ok:
            break
    out = res if res.ok else first
    out.attempts, out.masks = attempts, masks_note
    out.recipe = attempts[-1]["recipe"] if res.ok else ""
    if len(attempts) > 1:
        log.info("SfM on %s: %s after %d attempts (%s)", image_dir, out.status, len(attempts),
                 "; ".join(f"{a['recipe']}: {a['status']}" for a in attempts))
    return out


def _object_masks(image_dir: Path, frames: list[Path], work_dir: Path, cfg: SfMConfig):
    """COLMAP masks of the moving object for a turntable video: (mask folder or None, note)."""
    from vpdr.io.sequence import read_rgb
    from vpdr.reconstruct import masks

    mask_dir = work_dir / "masks"
    if mask_dir.exists():
        shutil.rmtree(mask_dir)
    if cfg.object_masks == "off":
        return None, ""
    images = np.stack([read_rgb(p) for p in frames])
    still = masks.static_fraction(images, cfg.mask_threshold)
    if cfg.object_masks == "auto" and still < cfg.turntable_static_fraction:
        return None, ""
    import cv2

    m = masks.moving_masks(images, cfg.mask_threshold, cfg.mask_dilate_px)
    mask_dir.mkdir(parents=True)
    for p, mi in zip(frames, m, strict=True):  # COLMAP reads <mask_path>/<image name>.png; 0 = no features there
        cv2.imwrite(str(mask_dir / f"{p.name}.png"), mi.astype(np.uint8) * 255)
    note = f"turntable: {still:.0%} of the pixels still" if cfg.object_masks == "auto" else \
        f"object_masks=on ({still:.0%} of the pixels still)"
    log.info("SfM on %s: %s; COLMAP sees the moving object only (masks cover %.0f%% of the frames)",
             image_dir, note, 100 * m.mean())
    return mask_dir, note


def _run_attempt(image_dir: Path, names: list[str], work_dir: Path, K, cfg: SfMConfig, log_path: Path,
                 source_frames: np.ndarray, mask_dir: Path | None = None) -> SfMResult:
    """One COLMAP run (child process) with one set of options, and the checks on its model."""
    from vpdr.geometry.camera import opencv_to_colmap_intrinsics

    n = len(names)
    work_dir.mkdir(parents=True, exist_ok=True)
    job = {
        "image_dir": str(image_dir.resolve()),
        "work_dir": str(work_dir.resolve()),
        "names": names,
        # COLMAP's pixel centres are at +0.5: the child only ever sees COLMAP-convention intrinsics
        "K_colmap": None if K is None else opencv_to_colmap_intrinsics(K).tolist(),
        "cfg": to_dict(cfg),
        "out": str((work_dir / "sfm_result.npz").resolve()),
        "mask_dir": None if mask_dir is None else str(Path(mask_dir).resolve()),
    }
    out = Path(job["out"])
    if out.exists():
        out.unlink()
    job_path = work_dir / "sfm_job.json"
    job_path.write_text(json.dumps(job, indent=1))

    env = dict(os.environ)
    # the child must import this very package, installed or not
    pkg_root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = pkg_root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env[var] = str(cfg.threads)
    t0 = time.perf_counter()
    log.info("SfM on %d frames of %s (%s mapper), COLMAP log: %s", n, image_dir, cfg.mapper, log_path)
    # append: the rule's log may already hold the workflow's own lines
    start = log_path.stat().st_size if log_path.exists() else 0
    with open(log_path, "a") as logf:
        try:
            proc = subprocess.run([sys.executable, "-m", "vpdr.reconstruct.sfm", str(job_path)],
                                  stdout=logf, stderr=subprocess.STDOUT, env=env, timeout=cfg.timeout_s)
            rc, timed_out = proc.returncode, False
        except subprocess.TimeoutExpired:
            rc, timed_out = None, True
    with open(log_path, "rb") as f:
        f.seek(start)
        log_text = f.read().decode(errors="replace")
    wall = time.perf_counter() - t0

    reason = ""
    if timed_out:
        reason = f"COLMAP did not finish within {cfg.timeout_s:g} s (SfMConfig.timeout_s)"
    elif rc != 0:
        if rc < 0:
            try:
                sig = signal.Signals(-rc).name
            except ValueError:
                sig = f"signal {-rc}"
            reason = f"COLMAP process killed by {sig}"
        else:
            reason = f"COLMAP process exited with status {rc}"
        tail = [ln for ln in log_text.strip().splitlines() if ln.strip()][-3:]
        if tail:
            reason += " (log: " + " | ".join(t.strip()[:200] for t in tail) + ")"
    elif not out.exists():
        reason = "COLMAP process wrote no result"
    if reason:
        log.warning("SfM failed on %s: %s", image_dir, reason)
        return _failed_result(names, cfg, reason, log_text, {"total": wall})

    with np.load(out, allow_pickle=False) as z:
        d = {k: z[k] for k in z.files}
    info = json.loads(str(d.pop("info")))
    info["timings"] = dict(info["timings"], total=wall)
    return _checked_result(names, d, info, cfg, source_frames, log_text, image_dir)


def check_model(model, database, image_names, cfg: SfMConfig | None = None,
                source_frames: np.ndarray | None = None) -> SfMResult:
    """The ground-truth-free checks of :func:`run_sfm` on an existing COLMAP model.

    The same code :func:`run_sfm` runs on its own models: registered fraction, 3D points per image,
    the weakest link between consecutive frames (3D points both see over the matches COLMAP
    verified between them, read from ``database``), the camera-step guard, and with
    ``cfg.split_at_breaks`` the cut at breaks. For a model made with COLMAP outside vpdr, or one
    edited in memory (the tests inject faults into good models this way).

    Args:
        model: a ``pycolmap.Reconstruction`` or the folder of a COLMAP model (binary or text).
        database: the COLMAP database the model was made from (its two-view geometries).
        image_names: (N,) the frames of the sequence in temporal order (names in the model and the
            database); frames the model does not hold count as unregistered.
        cfg: check thresholds (``min_*``, ``max_step_ratio``, ``split_at_breaks``).
        source_frames: (N,) source frame numbers for the step check; default 0..N-1.

    Returns:
        :class:`SfMResult` with ``status`` / ``reason`` as :func:`run_sfm` gives them (``mapper`` and
        ``matching`` are empty: unknown here; ``n_pairs`` = verified pairs in the database).

    Raises:
        ValueError: a missing model folder or database, or a model image not in ``image_names``.
    """
    import pycolmap

    cfg = cfg or SfMConfig()
    names = list(image_names)
    if source_frames is None:
        source_frames = np.arange(len(names))
    source_frames = np.asarray(source_frames)
    if source_frames.shape != (len(names),):
        raise ValueError(f"source_frames: expected shape ({len(names)},), got {source_frames.shape}")
    if not Path(database).is_file():
        raise ValueError(f"{database}: COLMAP database does not exist")
    if not isinstance(model, pycolmap.Reconstruction):
        if not Path(model).is_dir():
            raise ValueError(f"{model}: COLMAP model folder does not exist")
        model = pycolmap.Reconstruction(str(model))
    d, info = _read_model(model, database, names)
    db = pycolmap.Database.open(str(database))
    try:
        n_pairs = int(db.num_verified_image_pairs())
    finally:
        db.close()
    info.update(matching="", n_pairs=n_pairs, timings={}, n_models=1, other_model_sizes=[], error="")
    return _checked_result(names, d, info, cfg, source_frames, "", str(database), mapper="")


def _checked_result(names, d: dict, info: dict, cfg: SfMConfig, source_frames, log_text: str, where,
                    mapper: str | None = None) -> SfMResult:
    """Apply the checks (and the optional cut at breaks) to a model read by :func:`_read_model`."""
    from vpdr.geometry.camera import colmap_to_opencv_intrinsics

    res = {
        "registered": d["registered"].astype(bool),
        "R": d["R"], "T": d["T"],
    }
    breaks, trimmed = [], []
    if (cfg.split_at_breaks or cfg.trim_end_frames > 0) and len(d["link_shared"]) and not info.get("error"):
        a, b, brk = longest_unbroken_run(d["link_shared"], d["link_inliers"], cfg.min_num_inliers,
                                         cfg.min_link_ratio)
        n_reg = len(d["link_shared"]) + 1
        at_ends = a <= cfg.trim_end_frames and n_reg - b <= cfg.trim_end_frames
        if len(brk) and (cfg.split_at_breaks or at_ends):
            idx = np.flatnonzero(res["registered"])
            breaks = [(names[idx[j]], names[idx[j + 1]]) for j in brk]
            drop = np.concatenate([idx[:a], idx[b:]])
            if at_ends:
                trimmed = [names[i] for i in drop]
            res["registered"][drop] = False
            res["R"][drop], res["T"][drop] = np.nan, np.nan
            d["n_points3D"][drop] = 0
            d["link_shared"], d["link_inliers"] = d["link_shared"][a:b - 1], d["link_inliers"][a:b - 1]
            log.warning("SfM on %s: the model breaks between %s; kept the %d frames %s..%s of %d registered%s",
                        where, ", ".join(f"{x} and {y}" for x, y in breaks), b - a, names[idx[a]],
                        names[idx[b - 1]], len(idx), f" (trimmed {', '.join(trimmed)})" if trimmed else "")
    res["step_ratio"] = _step_ratio(res["R"], res["T"], res["registered"], source_frames)
    res["aim_deg"] = aim_angle(res["R"], res["T"], res["registered"])
    k_reg = int(res["registered"].sum())
    res["points_per_image"] = float(d["n_points3D"][res["registered"]].mean()) if k_reg else 0.0
    reg_names = [names[i] for i in np.flatnonzero(res["registered"])]
    res["link_ratio"], pair = link_ratio(d["link_shared"], d["link_inliers"], cfg.min_num_inliers)
    res["weakest_link"] = (reg_names[pair], reg_names[pair + 1]) if pair >= 0 else ("", "")
    reason = info.get("error", "") or _diagnose(res, cfg, log_text)
    result = SfMResult(
        image_names=names, R=res["R"], T=res["T"], registered=res["registered"],
        K=colmap_to_opencv_intrinsics(d["K_colmap"]), camera_model=info["camera_model"],
        camera_params=d["camera_params"], points3D=d["points3D"], points3D_rgb=d["points3D_rgb"],
        n_points3D=d["n_points3D"].astype(np.int64), mean_reprojection_error=float(info["mean_reproj"]),
        n_models=int(info["n_models"]), other_model_sizes=list(info["other_model_sizes"]),
        mapper=cfg.mapper if mapper is None else mapper, matching=info["matching"], n_pairs=int(info["n_pairs"]),
        step_ratio=res["step_ratio"], points_per_image=res["points_per_image"], aim_deg=res["aim_deg"],
        status="failed" if reason else "ok", reason=reason, timings=dict(info["timings"]), log=log_text,
        model_dir=info.get("model_dir", ""), link_shared=d["link_shared"].astype(np.int64),
        link_inliers=d["link_inliers"].astype(np.int64), link_ratio=res["link_ratio"],
        weakest_link=res["weakest_link"], breaks=breaks, trimmed=trimmed,
    )
    if reason:
        log.warning("SfM on %s: %s", where, reason)
    else:
        log.info("SfM on %s: %d/%d registered, %d points, %.2f px reprojection error", where,
                 k_reg, len(names), len(result.points3D), result.mean_reprojection_error)
    return result


def _failed_result(names, cfg, reason, log_text, timings) -> SfMResult:
    n = len(names)
    return SfMResult(
        image_names=names, R=np.full((n, 3, 3), np.nan), T=np.full((n, 3), np.nan),
        registered=np.zeros(n, bool), K=np.full((3, 3), np.nan), camera_model="",
        camera_params=np.zeros(0), points3D=np.zeros((0, 3)), points3D_rgb=np.zeros((0, 3), np.uint8),
        n_points3D=np.zeros(n, np.int64), mean_reprojection_error=float("nan"), n_models=0,
        other_model_sizes=[], mapper=cfg.mapper, matching="", n_pairs=0, step_ratio=float("nan"),
        points_per_image=0.0, status="failed", reason=reason, timings=timings, log=log_text,
    )


# ----------------------------------------------------------------------------------------------
# Child process: everything that touches pycolmap runs below, in `python -m vpdr.reconstruct.sfm`.


def _colmap_job(job: dict) -> None:
    import pycolmap

    cfg = from_dict(SfMConfig, job["cfg"], "sfm")
    names = job["names"]
    n = len(names)
    work = Path(job["work_dir"])
    image_dir = job["image_dir"]
    Kc = None if job["K_colmap"] is None else np.asarray(job["K_colmap"], dtype=np.float64)
    threads, seed = cfg.threads, cfg.seed
    pycolmap.set_random_seed(seed)

    db = work / "database.db"
    for p in (db, work / "database.db-wal", work / "database.db-shm"):
        if p.exists():
            p.unlink()
    sparse = work / "sparse"
    if sparse.exists():
        shutil.rmtree(sparse)
    sparse.mkdir(parents=True)
    timings = {}

    # --- features: one camera for the sequence
    reader = pycolmap.ImageReaderOptions()
    if Kc is not None:
        reader.camera_model = "PINHOLE"
        reader.camera_params = ",".join(repr(float(v)) for v in (Kc[0, 0], Kc[1, 1], Kc[0, 2], Kc[1, 2]))
    else:
        reader.camera_model = cfg.camera_model
    if job.get("mask_dir"):
        reader.mask_path = job["mask_dir"]
    ext = pycolmap.FeatureExtractionOptions()
    ext.num_threads = threads
    ext.max_image_size = cfg.max_image_size
    ext.use_gpu = False
    ext.sift.max_num_features = cfg.max_num_features
    ext.sift.peak_threshold = cfg.sift_peak_threshold
    ext.sift.upright = cfg.sift_upright
    ext.sift.domain_size_pooling = cfg.domain_size_pooling
    t = time.perf_counter()
    # Register the images first, in order: multi-threaded extraction would number them in the order
    # its threads finish, and the mappers' results depend on the numbering (two runs with 2 threads
    # gave different models). Extraction then reuses the existing image ids.
    pycolmap.Database.open(str(db)).close()  # creates the file and its tables
    pycolmap.import_images(db, image_dir, camera_mode=pycolmap.CameraMode.SINGLE, image_names=names,
                           options=reader)
    pycolmap.extract_features(db, image_dir, image_names=names, camera_mode=pycolmap.CameraMode.SINGLE,
                              reader_options=reader, extraction_options=ext, device=pycolmap.Device.cpu)
    timings["extraction"] = time.perf_counter() - t

    # --- matching
    mopt = pycolmap.FeatureMatchingOptions()
    mopt.num_threads = threads
    mopt.use_gpu = False
    mopt.guided_matching = cfg.guided_matching
    vopt = pycolmap.TwoViewGeometryOptions()
    vopt.min_num_inliers = cfg.min_num_inliers
    vopt.ransac.random_seed = seed
    vopt.ransac.num_threads = 1
    matching = cfg.matching
    if matching == "auto":
        matching = "exhaustive" if n < cfg.exhaustive_below else "sequential"
    t = time.perf_counter()
    if matching == "exhaustive":
        popt = pycolmap.ExhaustivePairingOptions()
        pycolmap.match_exhaustive(db, matching_options=mopt, pairing_options=popt, verification_options=vopt,
                                  device=pycolmap.Device.cpu)
        n_pairs = n * (n - 1) // 2
    else:
        # Our own pair list instead of match_sequential: it adds the loop-closing pairs without
        # COLMAP's loop detection (which needs a vocabulary tree and aborts here).
        pairs = sequential_pairs(n, cfg.overlap, cfg.quadratic_overlap, cfg.loop_closure, cfg.loop_overlap)
        pairs_path = work / "pairs.txt"
        pairs_path.write_text("".join(f"{names[i]} {names[j]}\n" for i, j in pairs))
        popt = pycolmap.ImportedPairingOptions()
        popt.match_list_path = str(pairs_path)
        pycolmap.match_image_pairs(db, matching_options=mopt, pairing_options=popt, verification_options=vopt,
                                   device=pycolmap.Device.cpu)
        n_pairs = len(pairs)
    timings["matching"] = time.perf_counter() - t

    # --- mapping
    fixed = Kc is not None and not cfg.refine_known_intrinsics
    t = time.perf_counter()
    if cfg.mapper == "incremental":
        opt = pycolmap.IncrementalPipelineOptions()
        opt.num_threads = threads
        opt.random_seed = seed
        opt.mapper.num_threads = threads
        opt.mapper.random_seed = seed
        opt.triangulation.random_seed = seed
        opt.mapper.abs_pose_min_num_inliers = cfg.abs_pose_min_num_inliers
        opt.mapper.abs_pose_min_inlier_ratio = cfg.abs_pose_min_inlier_ratio
        opt.triangulation.ignore_two_view_tracks = cfg.ignore_two_view_tracks
        opt.min_model_size = 3
        opt.ba_use_gpu = False
        if fixed:
            opt.ba_refine_focal_length = False
            opt.ba_refine_principal_point = False
            opt.ba_refine_extra_params = False
            opt.mapper.abs_pose_refine_focal_length = False
            opt.mapper.abs_pose_refine_extra_params = False
        models = pycolmap.incremental_mapping(db, image_dir, sparse, options=opt)
    else:
        opt = pycolmap.GlobalPipelineOptions()
        if cfg.deterministic_mapping:
            threads = 1
        opt.num_threads = threads
        opt.random_seed = seed
        gm = opt.mapper
        gm.num_threads = threads
        gm.random_seed = seed
        gm.rotation_averaging.random_seed = seed
        gm.global_positioning.random_seed = seed
        gm.global_positioning.use_gpu = False
        gm.retriangulation.random_seed = seed
        ba = gm.bundle_adjustment
        ba.ceres.use_gpu = False
        ba.ceres.solver_options.num_threads = threads
        if fixed:
            ba.refine_focal_length = False
            ba.refine_principal_point = False
            ba.refine_extra_params = False
        models = pycolmap.global_mapping(db, image_dir, sparse, options=opt)
    timings["mapping"] = time.perf_counter() - t

    info = {"matching": matching, "n_pairs": n_pairs, "timings": timings, "n_models": len(models),
            "other_model_sizes": [], "error": ""}
    if not models:
        d, model_info = _read_model(None, db, names)
        info["error"] = "COLMAP returned no model"
        if n >= 1:
            info["error"] += " (no image pair with enough verified matches to start; too little texture?)"
    else:
        # largest model by registered images; ties by 3D points, then by key for determinism
        keys = sorted(models, key=lambda k: (-models[k].num_reg_images(), -models[k].num_points3D(), k))
        rec = models[keys[0]]
        info["best_model"] = int(keys[0])
        # the kept model, for COLMAP's own tools (PatchMatch, export); models are written as sparse/<k>
        model_dir = work / "model"
        if model_dir.exists():
            shutil.rmtree(model_dir)
        model_dir.mkdir()
        rec.write(str(model_dir))
        info["model_dir"] = str(model_dir)
        info["other_model_sizes"] = [int(models[k].num_reg_images()) for k in keys[1:]]
        d, model_info = _read_model(rec, db, names)
    info.update(model_info)
    np.savez(job["out"] + ".tmp.npz", **d, info=json.dumps(info))
    os.replace(job["out"] + ".tmp.npz", job["out"])


def _read_model(rec, db_path, names: list[str]) -> tuple[dict, dict]:
    """Cameras, points and links of a ``pycolmap.Reconstruction`` (None: nothing registered).

    Returns:
        (arrays, info): arrays R (N, 3, 3), T (N, 3) (NaN unregistered), registered (N,), n_points3D
        (N,), K_colmap (3, 3) (COLMAP's +0.5 pixel centres), camera_params, points3D (P, 3),
        points3D_rgb (P, 3), link_shared / link_inliers (k - 1,); info camera_model, mean_reproj.
    """
    n = len(names)
    d = {"R": np.full((n, 3, 3), np.nan), "T": np.full((n, 3), np.nan), "registered": np.zeros(n, bool),
         "n_points3D": np.zeros(n, np.int64), "K_colmap": np.full((3, 3), np.nan), "camera_params": np.zeros(0),
         "points3D": np.zeros((0, 3)), "points3D_rgb": np.zeros((0, 3), np.uint8),
         "link_shared": np.zeros(0, np.int64), "link_inliers": np.zeros(0, np.int64)}
    info = {"camera_model": "", "mean_reproj": float("nan")}
    if rec is None:
        return d, info
    index = {name: i for i, name in enumerate(names)}
    for img in rec.images.values():
        if not img.has_pose:
            continue
        if img.name not in index:
            raise ValueError(f"model image {img.name!r} is not one of the sequence's frames")
        i = index[img.name]
        cfw = img.cam_from_world()
        d["R"][i] = cfw.rotation.matrix()
        d["T"][i] = cfw.translation
        d["registered"][i] = True
        d["n_points3D"][i] = img.num_points3D
    cam = next(iter(rec.cameras.values()))
    d["K_colmap"] = np.asarray(cam.calibration_matrix(), dtype=np.float64)
    d["camera_params"] = np.asarray(cam.params, dtype=np.float64)
    info["camera_model"] = str(cam.model_name)
    info["mean_reproj"] = float(rec.compute_mean_reprojection_error())
    d["link_shared"], d["link_inliers"] = _links(rec, db_path, index)
    pids = sorted(rec.points3D)
    if pids:
        d["points3D"] = np.array([rec.points3D[p].xyz for p in pids], dtype=np.float64)
        d["points3D_rgb"] = np.array([rec.points3D[p].color for p in pids], dtype=np.uint8)
    return d, info


def _links(rec, db_path, index: dict) -> tuple[np.ndarray, np.ndarray]:
    """Per consecutive registered pair (input order, ``index``: name -> position): 3D points both
    images see, and the inlier matches of their two-view geometry in the database (0 when the
    pair was not matched)."""
    import pycolmap

    imgs = sorted((im for im in rec.images.values() if im.has_pose), key=lambda im: index[im.name])
    seen = [{p.point3D_id for p in im.points2D if p.has_point3D()} for im in imgs]
    shared = np.array([len(a & b) for a, b in zip(seen[:-1], seen[1:], strict=True)], np.int64)
    inliers = np.zeros(len(shared), np.int64)
    db = pycolmap.Database.open(str(db_path))
    try:
        ids = {im.name: im.image_id for im in db.read_all_images()}
        for k, (a, b) in enumerate(zip(imgs[:-1], imgs[1:], strict=True)):
            ia, ib = ids[a.name], ids[b.name]
            if db.exists_two_view_geometry(ia, ib):
                inliers[k] = len(db.read_two_view_geometry(ia, ib).inlier_matches)
    finally:
        db.close()
    return shared, inliers


def _main(argv: list[str]) -> int:
    if len(argv) != 1:
        sys.stderr.write("usage: python -m vpdr.reconstruct.sfm JOB.json\n")
        return 2
    import pycolmap

    # glog to stderr, which the parent sends to the rule's log
    pycolmap.logging.logtostderr = True
    pycolmap.logging.minloglevel = 0
    job = json.loads(Path(argv[0]).read_text())
    _colmap_job(job)
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
