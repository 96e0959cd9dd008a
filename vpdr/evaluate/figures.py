"""The paper's qualitative figures as PNG (matplotlib, Agg backend).

- figure 3 (:func:`plot_viewpoints`): test images with the ground-truth object drawn at the
  *predicted* viewpoint, after the global similarity T_G of the evaluation (supp. B.3), e_R per panel;
- figure 5 (:func:`plot_depth_maps`): image, predicted depth, predicted depth confidence and GT depth;
- figure 6 (:func:`plot_completion`): the completed cloud C_tau from two viewing angles beside the GT
  cloud, both in the test camera's frame as in the completion table (supp. B.4).

:func:`write_figures` builds all three from what the evaluation already loads: the VpDR-Net
checkpoint and the test sets of :mod:`vpdr.evaluate.testsets`, with the predictions of
:func:`vpdr.evaluate.predictions.vpdr_outputs`.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vpdr.evaluate.predictions import vpdr_outputs
from vpdr.evaluate.run import EvalConfig, _subsample
from vpdr.evaluate.testsets import TestSet, as_training_views, load_heldout_sequences, load_single_image
from vpdr.geometry import project, transform_points
from vpdr.metrics import absolute_pose_errors, adjust_poses, fit_global_similarity, zeta_scale
from vpdr.predict import false_colour

log = logging.getLogger(__name__)


@dataclass
class FigureConfig:
    """Options of the qualitative figures 3, 5 and 6 (config.yaml ``figures:``)."""

    n_images: int = 6  # test images per category in each figure (a seeded random choice)
    panel_inches: float = 2.0  # side of one square panel (inches)
    dpi: int = 100  # PNG resolution: one panel is panel_inches x dpi pixels wide and high
    max_points: int = 3000  # points drawn per cloud or overlay (a seeded subsample)
    columns: int = 6  # figure 3: panels per row


@dataclass
class CategoryFigureInputs:
    """What the figures need of one category (the ``evaluate`` rule's inputs, a subset)."""

    category: str
    modality: str  # "rgb" (SfM units: T_G with scale, clouds rescaled by zeta) or "rgbd" (metric)
    checkpoint: str | Path  # VpDR-Net after stage 2
    testset_dir: str | Path | None = None  # single-image test set (synthetic data)
    heldout_sequences: Sequence = field(default_factory=tuple)
    heldout_ground_truth: Sequence = field(default_factory=tuple)


# --- helpers ---------------------------------------------------------------------------------------

def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _check_len(name: str, x, n: int) -> None:
    if len(x) != n:
        raise ValueError(f"{name}: expected {n} entries (one per image), got {len(x)}")


def _check_images(images) -> np.ndarray:
    images = np.asarray(images)
    if images.ndim != 4 or images.shape[-1] != 3:
        raise ValueError(f"images: expected (N, H, W, 3), got {images.shape}")
    return images


def _save(fig, path) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    # No bbox_inches="tight": the PNG is exactly figsize x dpi pixels.
    fig.savefig(path, dpi=fig.dpi)
    _plt().close(fig)


def _empty_figure(path, text: str, panel: float, dpi: int) -> None:
    plt = _plt()
    fig = plt.figure(figsize=(2 * panel, panel), dpi=dpi)
    fig.text(0.5, 0.5, text, ha="center", va="center", fontsize=8, wrap=True)
    _save(fig, path)


def overlay_points(points, K, R, T, image_shape) -> tuple[np.ndarray, np.ndarray]:
    """Pixels of world points seen by the camera ``(K, R, T)`` (figure 3's overlay).

    Args:
        points: (P, 3) world points; K: (3, 3); R: (3, 3), T: (3,) world-to-camera pose;
        image_shape: (H, W).

    Returns:
        uv (P, 2) pixel coordinates (OpenCV centres) and visible (P,) bool: in front of the
        camera and inside the image.
    """
    points, K, R, T = (np.asarray(a, np.float64) for a in (points, K, R, T))
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points: expected (P, 3), got {points.shape}")
    if K.shape != (3, 3) or R.shape != (3, 3) or T.shape != (3,):
        raise ValueError(f"expected K (3, 3), R (3, 3), T (3,), got {K.shape}, {R.shape}, {T.shape}")
    H, W = image_shape[:2]
    uv, z = project(K, transform_points(R, T, points))
    with np.errstate(invalid="ignore"):
        visible = (z > 0) & np.all(np.isfinite(uv), 1) & (uv[:, 0] > -0.5) & (uv[:, 0] < W - 0.5) \
            & (uv[:, 1] > -0.5) & (uv[:, 1] < H - 0.5)
    return uv, visible


def adjusted_viewpoints(ts: TestSet, R_pred, T_pred, metric: bool):
    """Predictions in the GT frame, as the evaluation scores them (``vpdr.evaluate.run.pose_metrics``).

    T_G is fitted on the images ``ts.fit`` (scale only for SfM data) and applied to every image.

    Args:
        R_pred: (N, 3, 3), T_pred: (N, 3) predicted poses for all of ``ts``'s images.

    Returns:
        R (N, 3, 3), T (N, 3) adjusted poses and e_R (N,) in degrees.
    """
    R_pred, T_pred = np.asarray(R_pred, np.float64), np.asarray(T_pred, np.float64)
    if R_pred.shape != (len(ts), 3, 3) or T_pred.shape != (len(ts), 3):
        raise ValueError(f"expected R_pred ({len(ts)}, 3, 3), T_pred ({len(ts)}, 3), got {R_pred.shape}, "
                         f"{T_pred.shape}")
    f = ts.fit
    tg = fit_global_similarity(ts.R[f], ts.T[f], R_pred[f], T_pred[f], with_scale=not metric)
    R, T = adjust_poses(R_pred, T_pred, tg)
    e_R, _ = absolute_pose_errors(ts.R, ts.T, R_pred, T_pred, tg)
    return R, T, e_R


def completed_clouds(pred: dict, R_gt, T_gt, gt_clouds, tau: float, metric: bool):
    """C_tau and the GT cloud in each test camera's frame (as ``vpdr.evaluate.run._completion_rows``).

    C_tau keeps the support points with ``delta >= tau / M``; SfM predictions are rescaled by zeta.

    Args:
        pred: :func:`vpdr_outputs` of N images (needs S (N, M, 3), delta (N, M), R, T).
        R_gt: (N, 3, 3), T_gt: (N, 3) GT poses; gt_clouds: N (P_i, 3) GT clouds in the world frame.

    Returns:
        (completed, gt): two lists of N (n_i, 3) arrays.
    """
    if "S" not in pred:
        raise ValueError("completed_clouds: the predictions have no point clouds (Phi_pcl)")
    S, delta = pred["S"], pred["delta"]
    n = len(S)
    _check_len("R_gt", R_gt, n)
    _check_len("gt_clouds", gt_clouds, n)
    M = S.shape[1]
    completed, gt = [], []
    for i in range(n):
        G = transform_points(np.asarray(R_gt[i], np.float64), np.asarray(T_gt[i], np.float64),
                             np.asarray(gt_clouds[i], np.float64)[None])[0]
        C = transform_points(pred["R"][i].astype(np.float64), pred["T"][i].astype(np.float64),
                             S[i][delta[i] >= tau / M][None].astype(np.float64))[0]
        if len(C) and not metric:
            C = zeta_scale(G, C) * C
        completed.append(C)
        gt.append(G)
    return completed, gt


# --- the figures -----------------------------------------------------------------------------------

def plot_viewpoints(path, images, K, clouds, R, T, e_R, labels=None, columns: int = 6, panel: float = 2.0,
                    dpi: int = 100, max_points: int = 3000, seed: int = 0) -> None:
    """Figure 3: each image with its GT cloud projected at the (adjusted) predicted viewpoint.

    Args:
        images: (N, H, W, 3) uint8; K: (N, 3, 3) their intrinsics.
        clouds: N (P_i, 3) GT clouds in the GT world frame.
        R: (N, 3, 3), T: (N, 3) predicted poses in the GT frame (:func:`adjusted_viewpoints`).
        e_R: (N,) rotation errors in degrees (panel titles); labels: N strings (e.g. the class).

    The PNG is ``columns x ceil(N / columns)`` panels of ``panel x dpi`` pixels (``min(N, columns)``
    columns).
    """
    images = _check_images(images)
    n = len(images)
    for name, x in (("K", K), ("clouds", clouds), ("R", R), ("T", T), ("e_R", e_R)):
        _check_len(name, x, n)
    labels = [""] * n if labels is None else list(labels)
    _check_len("labels", labels, n)
    if n == 0:
        return _empty_figure(path, "no test images", panel, dpi)
    rng = np.random.default_rng(seed)
    cols = min(n, columns)
    rows = -(-n // cols)
    plt = _plt()
    fig, axes = plt.subplots(rows, cols, figsize=(cols * panel, rows * panel), dpi=dpi, squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for i in range(n):
        ax = axes.flat[i]
        ax.imshow(images[i])
        P = _subsample(np.asarray(clouds[i], np.float64), max_points, rng)
        uv, vis = overlay_points(P, K[i], R[i], T[i], images[i].shape)
        z = transform_points(np.asarray(R[i], np.float64), np.asarray(T[i], np.float64), P[None])[0][:, 2]
        # bright colour map: the points must stand out on textured images; colour = depth
        ax.scatter(uv[vis, 0], uv[vis, 1], c=z[vis], s=1.5, cmap="spring", alpha=0.7, linewidths=0)
        ax.set_xlim(-0.5, images[i].shape[1] - 0.5)
        ax.set_ylim(images[i].shape[0] - 0.5, -0.5)
        ax.set_title(f"{labels[i]} $e_R$={float(e_R[i]):.1f}°".strip(), fontsize=7)
    fig.subplots_adjust(left=0.01, right=0.99, bottom=0.01, top=0.93, wspace=0.05, hspace=0.15)
    _save(fig, path)


def _resize_nearest(x: np.ndarray, h: int, w: int) -> np.ndarray:
    import cv2

    return cv2.resize(x, (w, h), interpolation=cv2.INTER_NEAREST)  # as _depth_rows: no mixed depths


def plot_depth_maps(path, images, depth, sigma_depth, gt_depth, labels=None, shared_range=True,
                    panel: float = 2.0, dpi: int = 100) -> None:
    """Figure 5: one row per image: image, predicted depth, confidence (-sigma_depth), GT depth.

    Args:
        images: (N, H, W, 3) uint8; depth, sigma_depth: (N, h, w) predictions (network resolution);
        gt_depth: (N, H', W') GT depth (0 = none), resized to (h, w) by nearest neighbour.

    False-colour ranges are the 2nd-98th percentiles on the GT object pixels (GT depth > 0):
    with ``shared_range`` (metric data) the predicted depth uses the GT depth's range, else (SfM
    units, where the prediction's scale is arbitrary) its own values'. The confidence map has its
    own range. ``shared_range``: one bool, or N (one per row). The PNG is 4 x N panels.
    """
    images = _check_images(images)
    depth, sigma_depth = np.asarray(depth, np.float32), np.asarray(sigma_depth, np.float32)
    n = len(images)
    if depth.ndim != 3 or depth.shape != sigma_depth.shape:
        raise ValueError(f"depth, sigma_depth: expected the same (N, h, w), got {depth.shape}, "
                         f"{sigma_depth.shape}")
    _check_len("depth", depth, n)
    _check_len("gt_depth", gt_depth, n)
    labels = [""] * n if labels is None else list(labels)
    _check_len("labels", labels, n)
    shared = np.broadcast_to(np.asarray(shared_range, bool), (n,)) if np.ndim(shared_range) == 0 \
        else np.asarray(shared_range, bool)
    _check_len("shared_range", shared, n)
    if n == 0:
        return _empty_figure(path, "no test images with depth", panel, dpi)
    h, w = depth.shape[1:]
    plt = _plt()
    fig, axes = plt.subplots(n, 4, figsize=(4 * panel, n * panel), dpi=dpi, squeeze=False)
    for i in range(n):
        gt = _resize_nearest(np.asarray(gt_depth[i], np.float32), h, w)
        obj = gt > 0 if (gt > 0).any() else np.ones_like(gt, bool)
        lo, hi = np.percentile(gt[obj], [2, 98]) if (gt > 0).any() else np.percentile(depth[i], [2, 98])
        plo, phi = (lo, hi) if shared[i] else np.percentile(depth[i][obj], [2, 98])
        # false_colour gives BGR (OpenCV); matplotlib wants RGB
        panels = (images[i], false_colour(depth[i], plo, phi)[..., ::-1],
                  false_colour(-sigma_depth[i])[..., ::-1],
                  np.where((gt > 0)[..., None], false_colour(gt, lo, hi)[..., ::-1], 0).astype(np.uint8))
        titles = (labels[i], f"depth [{plo:.2f}, {phi:.2f}]", "confidence $-\\sigma$",
                  f"GT depth [{lo:.2f}, {hi:.2f}]")
        for ax, im, t in zip(axes[i], panels, titles, strict=True):
            ax.imshow(im)
            ax.set_title(t, fontsize=7)
            ax.axis("off")
    fig.subplots_adjust(left=0.01, right=0.99, bottom=0.01, top=1 - 0.12 / n, wspace=0.05, hspace=0.2)
    _save(fig, path)


def _plot_cloud(ax, P: np.ndarray, lo, hi, elev: float, azim: float) -> None:
    # Camera frame (x right, y down, z forward) shown as (x, z, -y): the image's up is up.
    if len(P):
        ax.scatter(P[:, 0], P[:, 2], -P[:, 1], s=0.3, c=P[:, 2], cmap="viridis", linewidths=0)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[2], hi[2])
    ax.set_zlim(-hi[1], -lo[1])
    ax.set_box_aspect((hi[0] - lo[0], hi[2] - lo[2], hi[1] - lo[1]))
    ax.view_init(elev=elev, azim=azim)
    ax.set_axis_off()


def plot_completion(path, images, completed, gt, labels=None, views=((10.0, -90.0), (10.0, 0.0)),
                    panel: float = 2.0, dpi: int = 100, max_points: int = 3000, seed: int = 0) -> None:
    """Figure 6: one row per image: image, C_tau from two viewing angles, the GT cloud from the same two.

    Args:
        images: (N, H, W, 3) uint8; completed, gt: N (n_i, 3) clouds in the test camera's frame
            (:func:`completed_clouds`).
        views: two (elevation, azimuth) pairs in degrees; azimuth -90 looks along the camera's axis.

    Both clouds of a row share the axes (the GT cloud's bounding box, padded 10%). The PNG is
    5 x N panels.
    """
    images = _check_images(images)
    n = len(images)
    _check_len("completed", completed, n)
    _check_len("gt", gt, n)
    labels = [""] * n if labels is None else list(labels)
    _check_len("labels", labels, n)
    for name, clouds in (("completed", completed), ("gt", gt)):
        for P in clouds:
            if np.ndim(P) != 2 or np.shape(P)[1] != 3:
                raise ValueError(f"{name}: expected (n, 3) clouds, got {np.shape(P)}")
    if n == 0:
        return _empty_figure(path, "no test images with clouds", panel, dpi)
    rng = np.random.default_rng(seed)
    plt = _plt()
    fig = plt.figure(figsize=(5 * panel, n * panel), dpi=dpi)
    for i in range(n):
        G = np.asarray(gt[i], np.float64)
        C = np.asarray(completed[i], np.float64)
        lo, hi = G.min(0), G.max(0)
        pad = 0.1 * np.maximum(hi - lo, 1e-6)
        lo, hi = lo - pad, hi + pad
        ax = fig.add_subplot(n, 5, 5 * i + 1)
        ax.imshow(images[i])
        ax.set_title(labels[i], fontsize=7)
        ax.axis("off")
        for j, (P, name) in enumerate(((C, "$C_\\tau$"), (G, "GT"))):
            P = _subsample(P, max_points, rng)
            for k, (elev, azim) in enumerate(views):
                ax = fig.add_subplot(n, 5, 5 * i + 2 + 2 * j + k, projection="3d")
                _plot_cloud(ax, P, lo, hi, elev, azim)
                ax.set_title(f"{name} ({len(C) if j == 0 else len(G)} pts), az {azim:.0f}°", fontsize=6)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.0, top=1 - 0.1 / n, wspace=0.0, hspace=0.15)
    _save(fig, path)


# --- from the DAG's inputs -------------------------------------------------------------------------

_SHORT = {"single-image": "single image", "heldout-sequences": "held-out seq."}


def _pick(ts: TestSet, n: int, rng) -> np.ndarray:
    """A seeded choice of ``n`` scored images (``ts.test``), in order."""
    cand = np.flatnonzero(ts.test)
    return np.sort(rng.choice(cand, min(n, len(cand)), replace=False))


def category_panels(model, testsets: Sequence[TestSet], category: str, metric: bool, cfg: EvalConfig,
                    fig_cfg: FigureConfig, seed: int) -> dict[str, dict]:
    """The panels of one category for the three figures.

    Figure 3 uses the single-image test set when there is one (the paper's Pascal3D figure),
    else the held-out sequences; figures 5 and 6 use the held-out sequences (GT depth), figure 6
    falls back to the single-image set.

    Returns:
        {"viewpoints": dict(images, K, clouds, R, T, e_R, labels), "depth": dict(images, depth,
        sigma_depth, gt_depth, labels), "completion": dict(images, completed, gt, labels)}; a figure
        this category has nothing for is absent.
    """
    rng = np.random.default_rng(seed)
    by_name = {ts.name: ts for ts in testsets}
    out: dict[str, dict] = {}
    ts = by_name.get("single-image", by_name.get("heldout-sequences"))
    if ts is not None:
        p = vpdr_outputs(model, ts.images, ts.K, seed=seed, with_clouds=False)
        R, T, e_R = adjusted_viewpoints(ts, p["R"], p["T"], metric)
        idx = _pick(ts, fig_cfg.n_images, rng)
        out["viewpoints"] = dict(images=ts.images[idx], K=ts.K[idx],
                                 clouds=[ts.clouds[ts.instance[i]] for i in idx], R=R[idx], T=T[idx],
                                 e_R=e_R[idx], labels=[f"{category} ({_SHORT[ts.name]})"] * len(idx))
    hs = by_name.get("heldout-sequences")
    cs = hs if hs is not None else by_name.get("single-image")
    if cs is None:
        return out
    idx = _pick(cs, fig_cfg.n_images, rng)
    p = vpdr_outputs(model, cs.images[idx], cs.K[idx], seed=seed, with_clouds=True)
    labels = [f"{category} #{i}" for i in idx]
    if cs.depth is not None and "depth" in p:
        out["depth"] = dict(images=cs.images[idx], depth=p["depth"], sigma_depth=p["sigma_depth"],
                            gt_depth=cs.depth[idx], labels=labels, shared_range=[metric] * len(idx))
    if "S" in p:
        completed, gt = completed_clouds(p, cs.R[idx], cs.T[idx], [cs.clouds[cs.instance[i]] for i in idx],
                                         cfg.tau, metric)
        out["completion"] = dict(images=cs.images[idx], completed=completed, gt=gt, labels=labels)
    return out


def _concat(parts: list[dict], key: str) -> dict:
    """Merge the panels of several categories (images of different sizes are padded to the largest)."""
    sel = [p[key] for p in parts if key in p]
    if not sel:
        return {}
    H = max(d["images"].shape[1] for d in sel)
    W = max(d["images"].shape[2] for d in sel)
    merged: dict = {}
    for d in sel:
        for k, v in d.items():
            if k == "images":
                v = [np.pad(im, ((0, H - im.shape[0]), (0, W - im.shape[1]), (0, 0))) for im in v]
            merged.setdefault(k, []).extend(list(v))
    if "depth" in merged and len({d.shape for d in merged["depth"]}) > 1:
        raise ValueError("figure 5: the categories' networks have different input sizes")
    return {k: (np.stack(v) if k in ("images", "K", "R", "T", "e_R", "depth", "sigma_depth") else v)
            for k, v in merged.items()}


def write_figures(categories: Sequence[CategoryFigureInputs], viewpoints_png, depth_png, completion_png,
                  cfg: EvalConfig | None = None, fig_cfg: FigureConfig | None = None, seed: int = 0) -> None:
    """Figures 3, 5 and 6 for the given categories (rows or panels of each category, in order).

    Test sets are loaded as :func:`vpdr.evaluate.run.evaluate_category` loads them (same
    ``cfg.fit_fraction``, ``cfg.frames_per_sequence`` and seed, hence the same frames and T_G).
    A figure with no panel (e.g. user data without ground truth) says so in the PNG.
    """
    from vpdr.train import load_model

    cfg, fig_cfg = cfg or EvalConfig(), fig_cfg or FigureConfig()
    parts = []
    for c in categories:
        testsets = []
        if c.testset_dir is not None:
            testsets.append(load_single_image(c.testset_dir, cfg.fit_fraction))
        if len(c.heldout_sequences):
            testsets.append(load_heldout_sequences(c.heldout_sequences, c.heldout_ground_truth,
                                                   cfg.frames_per_sequence, seed))
        if not testsets:
            log.warning("%s: no test set with ground truth, no figure panels", c.category)
            continue
        model, ck = load_model(c.checkpoint)
        views = ck.get("input", {"object_crop": False})
        testsets = [as_training_views(ts, views, model.config.height, model.config.width) for ts in testsets]
        parts.append(category_panels(model, testsets, c.category, c.modality == "rgbd", cfg, fig_cfg, seed))
        log.info("%s: figure panels %s", c.category, sorted(parts[-1]))
    kw = dict(panel=fig_cfg.panel_inches, dpi=fig_cfg.dpi)
    plot_viewpoints(viewpoints_png, **_or_empty(_concat(parts, "viewpoints"), "viewpoints"),
                    columns=fig_cfg.columns, max_points=fig_cfg.max_points, seed=seed, **kw)
    plot_depth_maps(depth_png, **_or_empty(_concat(parts, "depth"), "depth"), **kw)
    plot_completion(completion_png, **_or_empty(_concat(parts, "completion"), "completion"),
                    max_points=fig_cfg.max_points, seed=seed, **kw)


def _or_empty(d: dict, key: str) -> dict:
    """Arguments of a figure with no image (it then writes a 'no test images' PNG)."""
    if d:
        return d
    e = np.zeros((0, 1, 1, 3), np.uint8)
    if key == "viewpoints":
        return dict(images=e, K=[], clouds=[], R=[], T=[], e_R=[])
    if key == "depth":
        return dict(images=e, depth=np.zeros((0, 1, 1)), sigma_depth=np.zeros((0, 1, 1)), gt_depth=[])
    return dict(images=e, completed=[], gt=[])
