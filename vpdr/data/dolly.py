"""Views of a training frame's object from farther away ("dolly zoom"), rendered from its depth.

Walk-around videos film an object from about one object size away; photos of the same kind of
object are often taken from two or more (benchmarks/bench_camera_gap.py measured that gap as the
main cause of single-image errors). :func:`dolly_crop` makes the object crop of a frame as a camera
``factor`` times farther away along the ray through the object's centre would see it, with the
focal length scaled by the same factor so the object keeps its size in the crop: only the
perspective changes (far cameras see the object closer to an orthographic view).

How (written here: no library forward-warps RGB-D to a new camera): the frame is cut to the
training crop enlarged by ``context`` at ``factor`` times the network's resolution; that view is
forward-warped with its depth (:func:`vpdr.augment.warp.warp`, z-buffered) to the camera moved by
``dT = (factor - 1) * c`` (``c``: the object's centre in the camera frame, so its pixel does not
move); the object then spans ``1 / factor`` of the warped view, and the network's crop is the
window of the network's size around it (an integer shift of K: no second resampling). Pixels no
source pixel reaches (disocclusions, the crop's edge) keep the unwarped view's colour and get depth
0, conf 0 and mask False: nothing was measured there.

The new camera is ``(R, T + dT)`` with the crop's intrinsics: relative poses between two dollied
frames are those of the moved cameras, and z-depth is that of the moved camera.
"""

from __future__ import annotations

import numpy as np
import torch

from vpdr.augment.config import AugmentConfig
from vpdr.augment.warp import warp
from vpdr.data.crops import crop_frame
from vpdr.geometry import crop_intrinsics

DOLLY_CONTEXT = 1.25
"""The source view is the crop box enlarged by this: surfaces nearer than the object's centre (the
floor in front of it) shrink faster towards the centre and come from outside the crop box."""


def dolly_crop(image: np.ndarray, K: np.ndarray, box: np.ndarray, out_hw: tuple[int, int], factor: float,
               centre_cam: np.ndarray, depth: np.ndarray, conf: np.ndarray, mask: np.ndarray | None = None,
               context: float = DOLLY_CONTEXT) -> dict:
    """The crop ``box`` of a frame as seen from ``factor`` times farther away, at ``out_hw``.

    Args:
        image: (H, W, 3) uint8 frame (or a part of it); K: (3, 3) its intrinsics.
        box: (4,) the crop's pixel edges (x0, y0, x1, y1) in ``image``, aspect of ``out_hw``.
        out_hw: (h, w) network input size.
        factor: distance factor >= 1 (1 = the plain crop, up to rounding).
        centre_cam: (3,) the object's centre in this frame's camera frame (depth units).
        depth: (H, W) float32 z-depth (0 = unknown); conf: (H, W) float32 its confidence;
        mask: optional (H, W) bool object mask.

    Returns:
        dict: ``image`` (h, w, 3) uint8, ``K`` (3, 3) float64 of the new crop, ``depth``, ``conf``
        (h, w) float32 in the moved camera, ``mask`` (h, w) bool when given, ``inside`` (h, w) bool
        (pixels a source pixel reached), ``dT`` (3,) float64 the camera motion (new T = T + dT).
    """
    factor = float(factor)
    if not factor >= 1.0:
        raise ValueError(f"dolly_crop: factor must be >= 1, got {factor}")
    centre_cam = np.asarray(centre_cam, np.float64)
    if centre_cam.shape != (3,) or not centre_cam[2] > 0:
        raise ValueError(f"dolly_crop: expected the object centre (3,) in front of the camera, got {centre_cam}")
    h, w = out_hw
    box = np.asarray(box, np.float64)
    ctr, half = (box[:2] + box[2:]) / 2, (box[2:] - box[:2]) / 2
    big = np.concatenate([ctr - context * half, ctr + context * half])
    Hi, Wi = int(round(context * factor * h)), int(round(context * factor * w))
    src = crop_frame(image, K, big, (Hi, Wi), depth, conf, mask)
    Ki = src["K"]
    dT = (factor - 1.0) * centre_cam

    chans = [src["image"].astype(np.float32) / 255.0, src["conf"][..., None]]
    if mask is not None:
        chans.append(src["mask"].astype(np.float32)[..., None])
    x = torch.from_numpy(np.concatenate(chans, axis=-1)).permute(2, 0, 1)[None]
    d = torch.from_numpy(np.where(src["inside"], src["depth"], 0).astype(np.float32))[None]
    out = warp(x, d, torch.from_numpy(Ki)[None], torch.eye(3, dtype=torch.float64)[None],
               torch.from_numpy(dT)[None], cfg=AugmentConfig(colour="backward"))
    hole = out["hole"][0].numpy()
    y = out["image"][0].permute(1, 2, 0).numpy()

    # The window of the network's size around the object: the crop box shrunk by 1 / factor about
    # the object's centre pixel, which the motion along its ray leaves in place.
    c_px = Ki @ centre_cam
    c_px = c_px[:2] / c_px[2]
    scale = Wi / (big[2] - big[0])  # intermediate pixels per source pixel
    b = (box - np.tile(big[:2], 2)) * scale
    lo = c_px + (b[:2] - c_px) / factor
    x0 = int(np.clip(np.round(lo[0]), 0, Wi - w))
    y0 = int(np.clip(np.round(lo[1]), 0, Hi - h))
    win = (slice(y0, y0 + h), slice(x0, x0 + w))
    hole = hole[win]
    rgb = np.clip(np.round(y[win][..., :3] * 255.0), 0, 255).astype(np.uint8)
    rgb = np.where(hole[..., None], src["image"][win], rgb)
    res = {
        "image": np.ascontiguousarray(rgb),
        "K": crop_intrinsics(Ki, x0, y0),
        "depth": np.where(hole, 0, out["depth"][0].numpy()[win]).astype(np.float32),
        "conf": np.where(hole, 0, y[win][..., 3]).astype(np.float32),
        "inside": ~hole,
        "dT": dT,
    }
    if mask is not None:
        res["mask"] = ~hole & (y[win][..., 4] > 0.5)
    return res
