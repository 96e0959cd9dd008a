"""Which pixels does the viewpoint come from? Pose errors on edited test images.

A network trained from videos can learn the camera pose from the *scene* around the object (the
background moves with the camera as rigidly as the object does, and the relative-pose losses
reward any cue), which does not carry over to single images of other objects in other scenes.
:func:`background_dependence` measures it with the ground-truth object masks of a test set: the
same images with the background replaced (grey, or another image's), with the object (or its
box) removed, cropped around the object as the single-image protocol crops (the pose is
unchanged by a crop: only K changes, and the network does not see K), and, given the training
intrinsics, resampled to them (the same camera with the training cameras' K; uncovered borders
in the mean colour). Each variant is scored with the same
table-1 metrics (:func:`vpdr.evaluate.run.pose_metrics`, T_G refitted per variant).

Reading it: a network that looks at the object keeps its error with another background and loses
it with the object's box removed; one that reads the scene does the opposite. Pasting an object on
another background, or on grey, is also unlike every training image, so a loss there is an upper
bound on the background's share.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import scipy.spatial

from vpdr.evaluate.predictions import vpdr_outputs
from vpdr.evaluate.run import EvalConfig, pose_metrics
from vpdr.evaluate.testsets import TestSet
from vpdr.geometry import scale_intrinsics
from vpdr.synth.testset import crop_and_resize, crop_box

VARIANTS = ("original", "grey background", "other background", "object removed", "object box removed",
            "object crop")
TRAINING_INTRINSICS = "training intrinsics"


def _fill(images: np.ndarray, where: np.ndarray, value: np.ndarray) -> np.ndarray:
    """Copy of ``images`` (N, H, W, 3) with ``where`` (N, H, W) pixels set from ``value`` (per pixel or colour)."""
    out = images.copy()
    out[where] = value[where] if value.ndim == 4 else value
    return out


def pixel_boxes(masks: np.ndarray) -> np.ndarray:
    """(N, H, W) bool masks -> (N, 4) int64 bounding boxes ``(u0, v0, u1, v1)`` in pixels, ends
    exclusive (``mask[v0:v1, u0:u1]`` holds every mask pixel); an empty mask gives (0, 0, 0, 0)."""
    out = np.zeros((len(masks), 4), np.int64)
    for i, mk in enumerate(masks):
        vs, us = np.nonzero(mk)
        if len(us):
            out[i] = us.min(), vs.min(), us.max() + 1, vs.max() + 1
    return out


def box_only_poses(ts: TestSet, reference: TestSet) -> tuple[np.ndarray, np.ndarray]:
    """The answer of a predictor that sees only what "object box removed" leaves of the object: its box.

    Each image of ``ts`` gets the true pose of the ``reference`` image whose mask box (corners as
    fractions of the image width and height) is nearest (Euclidean; SciPy's KD-tree). With reference
    images of training-split instances (the single-image protocol's validation set), its error
    against the truth says how much viewpoint the box's shape and place alone carry, i.e. how far
    below chance an "object box removed" answer can go without any cue outside the object.

    Args:
        ts, reference: test sets with ``masks`` (N, H, W) / (M, H, W); their images may differ in size.

    Returns:
        R (N, 3, 3), T (N, 3): world-to-camera poses (the reference's frame and units).
    """
    if ts.masks is None or reference.masks is None:
        raise ValueError(f"box_only_poses: {ts.name} and {reference.name} need object masks")

    def corners(t):
        H, W = t.masks.shape[1:3]
        return pixel_boxes(t.masks) / np.array([W, H, W, H], np.float64)

    ref = corners(reference)
    keep = np.nonzero(reference.masks.reshape(len(ref), -1).any(1))[0]
    if not len(keep):
        raise ValueError(f"box_only_poses: no reference image of {reference.name} shows the object")
    _, j = scipy.spatial.cKDTree(ref[keep]).query(corners(ts))
    return reference.R[keep[j]], reference.T[keep[j]]


def edited_images(ts: TestSet, variant: str, crop_margin: float = 1.1,
                  K_train: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The test images of one variant and their intrinsics.

    Args:
        ts: a test set with ``masks`` (N, H, W) bool.
        variant: one of :data:`VARIANTS`. "grey background" / "object removed" fill with the
            test set's mean colour; "other background" takes image ``(i + N // 2) mod N``'s
            background (images of other sequences where the set is grouped by sequence);
            "object removed" keeps the silhouette (its outline is an object cue), "object box
            removed" fills the mask's bounding box (background only, up to the box's shape);
            "object crop" crops the object's mask box enlarged by ``crop_margin``, widened to the
            image's aspect and resized to the image size (the single-image protocol's crop);
            "training intrinsics" resamples each image to ``K_train`` (3, 3), the training
            cameras' intrinsics at the image's size (see :func:`background_dependence`).

    Returns:
        images (N, H, W, 3) uint8, K (N, 3, 3).
    """
    if ts.masks is None:
        raise ValueError(f"{ts.name}: background_dependence needs object masks")
    if variant not in (*VARIANTS, TRAINING_INTRINSICS):
        raise ValueError(f"variant: expected one of {(*VARIANTS, TRAINING_INTRINSICS)}, got {variant!r}")
    imgs, m = ts.images, ts.masks
    mean = imgs.reshape(-1, 3).mean(0).round().astype(np.uint8)
    if variant == "original":
        return imgs, ts.K
    if variant == "grey background":
        return _fill(imgs, ~m, mean), ts.K
    if variant == "object removed":
        return _fill(imgs, m, mean), ts.K
    if variant == "object box removed":
        box = np.zeros_like(m)
        for i, (u0, v0, u1, v1) in enumerate(pixel_boxes(m)):
            box[i, v0:v1, u0:u1] = True  # an empty mask gives an empty slice
        return _fill(imgs, box, mean), ts.K
    if variant == "other background":
        j = (np.arange(len(imgs)) + len(imgs) // 2) % len(imgs)
        return _fill(imgs, ~m, imgs[j]), ts.K
    H, W = imgs.shape[1:3]
    if variant == TRAINING_INTRINSICS:
        if K_train is None:
            raise ValueError("variant 'training intrinsics' needs K_train")
        Kt = np.asarray(K_train, np.float64)
        out = [cv2.warpPerspective(im, Kt @ np.linalg.inv(K), (W, H), flags=cv2.INTER_LINEAR,
                                   borderMode=cv2.BORDER_CONSTANT, borderValue=tuple(int(c) for c in mean))
               for im, K in zip(imgs, ts.K, strict=True)]
        return np.stack(out), np.repeat(Kt[None], len(imgs), 0)
    out, Ks = [], []
    for im, mk, K in zip(imgs, m, ts.K, strict=True):
        if not mk.any():  # no object in view: keep the frame
            out.append(im)
            Ks.append(K)
            continue
        _, box = crop_box(mk, crop_margin, H / W)
        c, Kc = crop_and_resize(im, box, (H, W), K)
        out.append(c)
        Ks.append(Kc)
    return np.stack(out), np.stack(Ks)


def background_dependence(model, ts: TestSet, metric: bool, cfg: EvalConfig | None = None,
                          variants=VARIANTS, seed: int = 0, K_train: np.ndarray | None = None) -> list[dict]:
    """Table-1 pose metrics of ``model`` (a VpDR-Net) on each edited variant of ``ts``.

    Args:
        model: a :class:`vpdr.models.VpDRNet`; ts: a test set with masks; metric: the poses
            are metric (RGBD: T_G without scale).
        K_train: (3, 3) the checkpoint's training intrinsics at the *network* resolution
            (``K_train`` in the checkpoint); given, the "training intrinsics" variant is added.

    Returns:
        one dict per variant: ``variant``, ``e_R``, ``e_C``, ``e_R_rel``, ``e_T_rel``, ``AP_eR``,
        ``AP_eC``, ``n_images``, ``s_G`` (see :func:`vpdr.evaluate.run.pose_metrics`).
    """
    cfg = cfg or EvalConfig()
    rows = []
    H, W = ts.images.shape[1:3]
    c = model.config
    Kt = None if K_train is None else scale_intrinsics(np.asarray(K_train, np.float64), W / c.width, H / c.height)
    for v in (*variants, *([TRAINING_INTRINSICS] if Kt is not None else [])):
        imgs, K = edited_images(ts, v, K_train=Kt)
        p = vpdr_outputs(model, imgs, K, seed=seed, with_clouds=False)
        m = pose_metrics(dataclasses.replace(ts, images=imgs, K=K), p["R"].astype(np.float64),
                         p["T"].astype(np.float64), -p["sigma_R"], -p["sigma_T"], metric, cfg)
        rows.append({"variant": v, **m})
    return rows
