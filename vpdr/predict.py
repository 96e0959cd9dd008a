"""Single-image prediction with a trained VpDR-Net (paper sec. 3): viewpoint, depth, point clouds.

:func:`predict_images` runs the network on a batch of images and returns, per image, the absolute
viewpoint with its confidences, the depth map with its Laplace sigma, the partial cloud P_hat (the
back-projected depth points Phi_pcl sees, chosen by the test-time leave-out) and the completed cloud
C_tau, each in the camera frame and in the network's global (category) frame.
:func:`write_prediction` writes one image's result as files (the ``vpdr predict`` CLI, vpdr/cli.py).

Resolution and units. Images are resized (like the training frames, :func:`vpdr.data.frame_to_input`)
to the network's input size ``model.config.height x width``; every map is returned and written at
that *network resolution*, with ``K_net`` the intrinsics of the resized image, so that depth, K_net
and the clouds are consistent. An image of another aspect ratio is stretched (a warning is
logged). Lengths are in network units: metres for a network trained on metric (RGBD) sequences,
otherwise the arbitrary but category-consistent unit the network settled on.

Intrinsics. Depth and the clouds need K; without one, the checkpoint's median training intrinsics
(``K_train``, at the network resolution) are assumed, i.e. the image is taken to have the training
cameras' field of view; failing that, a 60 degree horizontal field of view.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import cv2
import numpy as np
import open3d as o3d
import torch

from vpdr.data.crops import crop_frame, expand_box, whole_image_box
from vpdr.data.pairs import frame_to_input
from vpdr.geometry import intrinsics_matrix, scale_intrinsics, transform_points
from vpdr.io.sequence import write_depth_png
from vpdr.losses import completed_cloud

log = logging.getLogger(__name__)

DEPTH_PNG_SCALE = 1000.0
"""16-bit depth PNGs store round(1000 x value): millimetres when network units are metres (the
project's depth-PNG convention, :func:`vpdr.io.sequence.read_depth_png` reads them back), values
clipped to 65535 (65.5 units)."""

DEFAULT_FOV_DEG = 60.0


def default_intrinsics(height: int, width: int, fov_deg: float = DEFAULT_FOV_DEG) -> np.ndarray:
    """(3, 3) pinhole K with a horizontal field of view ``fov_deg`` and the principal point centred."""
    f = 0.5 * width / np.tan(np.deg2rad(fov_deg) / 2)
    return intrinsics_matrix(f, f, (width - 1) / 2, (height - 1) / 2)


def _check_images(images) -> list[np.ndarray]:
    if isinstance(images, np.ndarray):
        if images.ndim != 4 or images.shape[-1] != 3:
            raise ValueError(f"predict_images: expected images (N, H, W, 3) uint8, got {images.shape}")
        images = list(images)
    out = []
    for i, im in enumerate(images):
        im = np.asarray(im)
        if im.ndim != 3 or im.shape[-1] != 3 or im.dtype != np.uint8:
            raise ValueError(f"predict_images: image {i}: expected (H, W, 3) uint8, "
                             f"got {im.shape} {im.dtype}")
        out.append(im)
    return out


@torch.no_grad()
def predict_images(model, images, K=None, *, K_default=None, tau: float = 0.5, n_points: int | None = None,
                   seed: int = 0, batch: int = 16, completion: bool = True, boxes=None,
                   crop_margin: float = 1.1) -> list[dict]:
    """Run VpDR-Net on images.

    Args:
        model: a :class:`vpdr.models.VpDRNet` (put in eval mode here).
        images: (N, H, W, 3) uint8 RGB, or a list of N such arrays of any sizes.
        K: (N, 3, 3) or (3, 3) intrinsics of the images as given (OpenCV pixel centres), or None.
        K_default: (3, 3) intrinsics at the network resolution used when ``K`` is None (e.g. the
            checkpoint's ``K_train``); None = a 60 degree horizontal field of view.
        tau: completed-cloud threshold in units of the uniform mass 1/M (C_tau keeps support points
            with delta_hat >= tau / M; the evaluation's ``evaluate.tau``).
        n_points: test-time leave-out size (default ``model.config.pcl_points_test``).
        seed: seed of the leave-out draw (results are deterministic given it).
        batch: images per forward pass.
        completion: run Phi_pcl (False, or a network without it: no clouds in the output). Its
            clouds mean something only for a stage-2 checkpoint (``ck["stage"] == 2``).
        boxes: optional per-image object boxes (N, 4) ``(x0, y0, x1, y1)`` at pixel edges (a row of
            NaN, or None for all: the whole image). A boxed image is cut as the object-centred
            training views are (:func:`vpdr.data.crops.crop_frame`): the box enlarged by
            ``crop_margin`` (the checkpoint's ``ck["input"]["crop_margin"]``), widened to the
            network's aspect, resized to its input, K following. Without ``K`` the crop is taken to
            have ``K_default`` (the training crops' median K for a network trained on crops).

    Returns:
        one dict per image, NumPy float32 arrays unless noted:

        - ``R`` (3, 3), ``T`` (3,): world-to-camera pose in the global frame (network units);
          ``sigma_R``, ``sigma_T``: floats, predicted Laplace / Gaussian scales (lower = more
          confident);
        - ``depth``, ``sigma_depth``: (h, w) at the network resolution, network units;
        - ``K_net`` (3, 3): intrinsics at the network resolution; ``image_size`` (H, W) of the input;
          ``crop_box`` (4,) the region of the input shown to the network (pixel edges);
        - with Phi_pcl: ``cloud_global`` (k, 3) C_tau and ``cloud_camera`` (k, 3) the same points in
          the camera frame (``p_cam = R p_global + T``); ``partial_global``, ``partial_camera``
          (n, 3) P_hat; ``support_global`` (M, 3) and ``delta`` (M,) all support points and masses.
    """
    images = _check_images(images)
    N = len(images)
    if K is not None:
        K = np.asarray(K, np.float64)
        if K.shape == (3, 3):
            K = np.broadcast_to(K, (N, 3, 3))
        if K.shape != (N, 3, 3):
            raise ValueError(f"predict_images: expected K (N={N}, 3, 3) or (3, 3), got {K.shape}")
    if boxes is not None:
        boxes = np.asarray(boxes, np.float64).reshape(-1, 4) if len(boxes) else np.zeros((0, 4))
        if boxes.shape != (N, 4):
            raise ValueError(f"predict_images: expected boxes (N={N}, 4), got {boxes.shape}")
    c = model.config
    h, w = c.height, c.width
    if K_default is None:
        K_default = default_intrinsics(h, w)
    K_default = np.asarray(K_default, np.float64)
    if K_default.shape != (3, 3):
        raise ValueError(f"predict_images: expected K_default (3, 3), got {K_default.shape}")
    model.eval()
    g = torch.Generator().manual_seed(seed)
    use_pcl = completion and model.pcl is not None
    outs: dict[str, list] = {}
    K_net, crop_boxes = [], []
    for i0 in range(0, N, batch):  # inputs are resized batch by batch: memory does not grow with N
        x = []
        for i in range(i0, min(i0 + batch, N)):
            H, W = images[i].shape[:2]
            if boxes is not None and np.isfinite(boxes[i]).all():
                box = expand_box(boxes[i], crop_margin, h / w)
                ci = crop_frame(images[i], K_default if K is None else K[i], box, (h, w))
                xi = frame_to_input(ci["image"], K_default if K is None else ci["K"], h, w)  # already (h, w)
                x.append(xi["image"])
                K_net.append(xi["K"])
                crop_boxes.append(box)
                continue
            if abs((H / W) / (h / w) - 1) > 0.02:
                log.warning("image %d: aspect %dx%d differs from the network's %dx%d; it is stretched",
                            i, W, H, w, h)
            # K_default is at the network resolution: express it at the image's
            Ki = scale_intrinsics(K_default, W / w, H / h) if K is None else K[i]
            xi = frame_to_input(images[i], Ki, h, w)
            x.append(xi["image"])
            K_net.append(xi["K"])
            crop_boxes.append(whole_image_box((H, W)))
        out = model(torch.stack(x))
        if use_pcl:
            out.update(model.complete_pointcloud(out, torch.stack(K_net[i0:]), n_points=n_points or c.pcl_points_test,
                                                 generator=g))
        for k in ("R", "T", "sigma_R", "sigma_T", "depth", "sigma_depth", "S", "delta", "P_global"):
            if k in out:
                outs.setdefault(k, []).append(out[k])
    K_net = torch.stack(K_net)
    o = {k: torch.cat(v) for k, v in outs.items()}
    results = []
    for i in range(N):
        r = {"R": o["R"][i].numpy(), "T": o["T"][i].numpy(), "sigma_R": float(o["sigma_R"][i]),
             "sigma_T": float(o["sigma_T"][i]), "K_net": K_net[i].numpy(), "image_size": images[i].shape[:2],
             "crop_box": crop_boxes[i]}
        if "depth" in o:
            r["depth"], r["sigma_depth"] = o["depth"][i].numpy(), o["sigma_depth"][i].numpy()
        if use_pcl:
            M = o["S"].shape[1]
            C = completed_cloud(o["S"][i], o["delta"][i], tau / M)[0]
            R, T = o["R"][i:i + 1], o["T"][i:i + 1]
            P = o["P_global"][i]
            r.update(cloud_global=C.numpy(), cloud_camera=transform_points(R, T, C[None])[0].numpy(),
                     partial_global=P.numpy(), partial_camera=transform_points(R, T, P[None])[0].numpy(),
                     support_global=o["S"][i].numpy(), delta=o["delta"][i].numpy())
        results.append(r)
    return results


def false_colour(x: np.ndarray, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    """(h, w) float map -> (h, w, 3) uint8 BGR turbo colour image (2nd-98th percentile by default)."""
    lo = float(np.percentile(x, 2)) if lo is None else lo
    hi = float(np.percentile(x, 98)) if hi is None else hi
    u = np.clip((x - lo) / max(hi - lo, 1e-12), 0, 1)
    return cv2.applyColorMap((u * 255).astype(np.uint8), cv2.COLORMAP_TURBO)


def write_cloud(path, points: np.ndarray) -> None:
    """Write (n, 3) points as a binary PLY (an empty cloud writes a valid file with 0 vertices)."""
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, np.float64).reshape(-1, 3)))
    if not o3d.io.write_point_cloud(str(path), pc, write_ascii=len(pc.points) == 0):
        raise OSError(f"{path}: could not write point cloud")


def write_prediction(pred: dict, out_dir, stem: str, fuse: bool = False, clouds: bool = True,
                     meta: dict | None = None) -> list[Path]:
    """Write one image's :func:`predict_images` result.

    Files (``out_dir/<stem>_*``):

    - ``_viewpoint.json``: ``R`` (3x3 nested lists), ``T``, ``sigma_R``, ``sigma_T`` (global frame,
      network units) plus ``K_net``, ``network_size`` [h, w], ``image_size`` [H, W], ``crop_box``
      (the part of the image shown to the network), ``depth_png_scale`` and ``meta``;
    - ``_depth.png`` and ``_depth_sigma.png``: uint16 PNGs of round(1000 x depth) and
      round(1000 x sigma_depth) at the network resolution (:data:`DEPTH_PNG_SCALE`; read back with
      :func:`vpdr.io.sequence.read_depth_png`); sigma is the depth's Laplace scale, so the
      confidence map is its inverse (lower sigma = more confident);
    - ``_depth_vis.png``: false colour, depth (left) and confidence 1 / sigma (right), for looking at;
    - ``_cloud.ply``: the completed cloud C_tau in the camera frame (``clouds`` and Phi_pcl);
      ``_cloud_fused.ply`` with ``fuse``: C_tau merged with the partial depth cloud P_hat (the
      paper's "-Fuse").

    Returns:
        the paths written.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    vp = {"R": np.asarray(pred["R"], float).tolist(), "T": np.asarray(pred["T"], float).tolist(),
          "sigma_R": float(pred["sigma_R"]), "sigma_T": float(pred["sigma_T"]),
          "frame": "global (world-to-camera: p_cam = R p + T)",
          "K_net": np.asarray(pred["K_net"], float).tolist(),
          "image_size": [int(v) for v in pred["image_size"]], "depth_png_scale": DEPTH_PNG_SCALE,
          "meta": meta or {}}
    if "crop_box" in pred:  # the part of the image the network saw (x0, y0, x1, y1, pixel edges)
        vp["crop_box"] = np.asarray(pred["crop_box"], float).tolist()
    if "depth" in pred:
        vp["network_size"] = list(pred["depth"].shape)
    p = out_dir / f"{stem}_viewpoint.json"
    p.write_text(json.dumps(vp, indent=1) + "\n")
    written.append(p)
    if "depth" in pred:
        d, s = pred["depth"], pred["sigma_depth"]
        if float(d.max()) * DEPTH_PNG_SCALE > 65535:
            log.warning("%s: depth up to %.1f units clipped to 65.5 in the 16-bit PNG", stem, float(d.max()))
        for name, m in (("depth", d), ("depth_sigma", s)):
            p = out_dir / f"{stem}_{name}.png"
            write_depth_png(p, m)
            written.append(p)
        p = out_dir / f"{stem}_depth_vis.png"
        if not cv2.imwrite(str(p), np.concatenate([false_colour(d), false_colour(1.0 / s)], axis=1)):
            raise OSError(f"{p}: could not write image")
        written.append(p)
    if clouds and "cloud_camera" in pred:
        p = out_dir / f"{stem}_cloud.ply"
        write_cloud(p, pred["cloud_camera"])
        written.append(p)
        if fuse:
            p = out_dir / f"{stem}_cloud_fused.ply"
            write_cloud(p, np.concatenate([pred["cloud_camera"], pred["partial_camera"]]))
            written.append(p)
    return written
