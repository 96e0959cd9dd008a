"""Object-centred crops and object masks, shared by the training loader and the test sets.

Boxes are ``(x0, y0, x1, y1)`` at pixel *edges* with OpenCV pixel centres (pixel ``u`` covers
``[u - 0.5, u + 0.5]``), so a box ``[-0.5, -0.5, W - 0.5, H - 0.5]`` is the whole ``W x H`` image.
A crop only changes the intrinsics: the crop of ``box`` resized to ``(h, w)`` is the exact affine
``u' = s (u - x0) - 0.5`` (same for v) with ``s = w / (x1 - x0)``, hence
``K_crop = scale_intrinsics(crop_intrinsics(K, x0 + 0.5, y0 + 0.5), s, s)``; poses, depths and
relative poses are unchanged.

Without ground truth the object is located by the sequence's fused cloud (in the store's world
frame): :func:`cloud_boxes` projects it with each frame's own (K, R, T); :func:`object_mask` keeps
the pixels inside the projected cloud whose back-projected depth lies near the cloud. For training
views (:class:`vpdr.data.PairBatches`): :func:`training_crop_box` (the test crops' margin and aspect,
plus jitter), :func:`crop_frame` (image, depth, confidence and mask cut alike), and for
scene-independent training :func:`composite` with :func:`random_texture` or other backgrounds.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial import ConvexHull, QhullError, cKDTree

from vpdr.geometry import crop_intrinsics, depth_to_points, invert_pose, project, scale_intrinsics, transform_points

CLOUD_BOX_PERCENTILES = (0.5, 99.5)
"""Percentiles of the projected cloud taken as the object box (robust to stray fused points;
measured: IoU 0.84-0.91 with the true mask's box on reconstructed cars and chairs)."""


def mask_box(mask: np.ndarray) -> np.ndarray:
    """(4,) box of a non-empty (H, W) bool mask at pixel edges."""
    vs, us = np.nonzero(mask)
    if len(us) == 0:
        raise ValueError("mask_box: empty mask")
    return np.array([us.min() - 0.5, vs.min() - 0.5, us.max() + 0.5, vs.max() + 0.5])


def expand_box(box: np.ndarray, margin: float, aspect: float) -> np.ndarray:
    """``box`` (4,) about its centre, ``margin`` times larger, then widened in one direction to
    height / width = ``aspect``."""
    c = (box[:2] + box[2:]) / 2
    w, h = (box[2:] - box[:2]) * margin
    if h / w < aspect:
        h = aspect * w
    else:
        w = h / aspect
    return np.array([c[0] - w / 2, c[1] - h / 2, c[0] + w / 2, c[1] + h / 2])


def crop_box(mask: np.ndarray, margin: float, aspect: float) -> tuple[np.ndarray, np.ndarray]:
    """Mask box and the crop box around it (x0, y0, x1, y1 at pixel edges, OpenCV centres).

    The crop box has the mask box's centre, is ``margin`` times larger, and is widened in one
    direction to height / width = ``aspect``.
    """
    bb = mask_box(mask)
    return bb, expand_box(bb, margin, aspect)


def _antialias_sigma(s: float) -> float:
    """Gaussian pre-filter before shrinking by ``s`` < 1 (0 when not shrinking)."""
    return 0.5 * np.sqrt(1.0 / s**2 - 1.0) if s < 1.0 else 0.0


def crop_and_resize(
    image: np.ndarray, box: np.ndarray, out_hw: tuple[int, int], K: np.ndarray, nearest: bool = False,
    fill=None,
) -> tuple[np.ndarray, np.ndarray]:
    """Crop ``box`` (pixel edges) and resize it to ``out_hw``; returns the crop and its K.

    The map is the exact affine ``u' = s (u - x0) - 0.5`` (same for v), so the returned
    ``K_crop = scale(crop(K))`` describes the crop exactly. Outside the image, edges repeat
    (``fill`` None) or take the constant ``fill``.
    """
    Ho, Wo = out_hw
    s = Wo / (box[2] - box[0])
    M = np.array([[s, 0.0, -s * box[0] - 0.5], [0.0, s, -s * box[1] - 0.5]])
    src = image
    if not nearest and s < 1.0:  # pre-filter against aliasing when shrinking
        src = cv2.GaussianBlur(image, (0, 0), _antialias_sigma(s))
    border = dict(borderMode=cv2.BORDER_REPLICATE) if fill is None else \
        dict(borderMode=cv2.BORDER_CONSTANT, borderValue=fill)
    out = cv2.warpAffine(src, M, (Wo, Ho), flags=cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR, **border)
    K_crop = scale_intrinsics(crop_intrinsics(K, box[0] + 0.5, box[1] + 0.5), s, s)
    return out, K_crop


def _check_cameras(K, R, T):
    K, R, T = (np.asarray(a, np.float64) for a in (K, R, T))
    N = len(K)
    if K.shape != (N, 3, 3) or R.shape != (N, 3, 3) or T.shape != (N, 3):
        raise ValueError(f"expected K (N, 3, 3), R (N, 3, 3), T (N, 3), got {K.shape}, {R.shape}, {T.shape}")
    return K, R, T


def cloud_boxes(points: np.ndarray, K: np.ndarray, R: np.ndarray, T: np.ndarray, image_size: tuple[int, int],
                percentiles: tuple[float, float] = CLOUD_BOX_PERCENTILES, min_points: int = 10,
                clip: bool = False) -> np.ndarray:
    """Per-frame object box: the cloud projected with each frame's own camera.

    Args:
        points: (P, 3) the sequence's fused cloud, world frame of the store (any unit).
        K: (N, 3, 3), R: (N, 3, 3), T: (N, 3) world-to-camera cameras of the frames.
        image_size: (H, W) of the frames K belongs to.
        percentiles: the box spans these percentiles of the projected u and v (stray points).
        min_points: frames with fewer points in front of the camera get a NaN box.
        clip: clip the boxes to the image; False keeps a partly visible object's full extent
            (an object-centred crop then keeps its scale, the part outside filled).

    Returns:
        (N, 4) float64 boxes (x0, y0, x1, y1) at pixel edges; NaN rows where the cloud is not seen.
    """
    points = np.asarray(points, np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"cloud_boxes: expected points (P, 3), got {points.shape}")
    K, R, T = _check_cameras(K, R, T)
    H, W = image_size
    out = np.full((len(K), 4), np.nan)
    for i in range(len(K)):  # one frame at a time: (N, P, 3) at once would be N x 0.7 MB
        uv, z = project(K[i], transform_points(R[i], T[i], points))
        uv = uv[z > 0]  # behind the camera: no pixel
        if len(uv) < min_points:
            continue
        lo, hi = np.percentile(uv, percentiles, axis=0)
        out[i] = [lo[0] - 0.5, lo[1] - 0.5, hi[0] + 0.5, hi[1] + 0.5]  # centres -> pixel edges
    if clip:
        out[:, [0, 2]] = np.clip(out[:, [0, 2]], -0.5, W - 0.5)
        out[:, [1, 3]] = np.clip(out[:, [1, 3]], -0.5, H - 0.5)
    return out


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of boxes (..., 4) and (..., 4) (pixel-edge coordinates); NaN boxes give NaN."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    lo, hi = np.maximum(a[..., :2], b[..., :2]), np.minimum(a[..., 2:], b[..., 2:])
    inter = np.prod(np.clip(hi - lo, 0, None), axis=-1)
    area = np.prod(a[..., 2:] - a[..., :2], axis=-1) + np.prod(b[..., 2:] - b[..., :2], axis=-1)
    return inter / (area - inter)


def whole_image_box(image_size: tuple[int, int]) -> np.ndarray:
    """(4,) the box of a whole (H, W) image."""
    H, W = image_size
    return np.array([-0.5, -0.5, W - 0.5, H - 0.5])


def training_crop_box(box: np.ndarray, margin: float, aspect: float, rng: np.random.Generator | None = None,
                      scale_jitter: float = 0.0, centre_jitter: float = 0.0) -> np.ndarray:
    """The crop of a training frame: ``box`` enlarged and widened as the test crops are
    (:func:`expand_box`), then jittered.

    The crop side is multiplied by a log-uniform factor in ``[1 / (1 + scale_jitter), 1 + scale_jitter]``
    and its centre moved by up to ``centre_jitter`` times the crop's width (x) and height (y),
    uniformly. The three numbers are always drawn from ``rng`` (in that order), so later draws do not
    depend on the jitter amplitudes; ``rng`` None = no jitter.
    """
    c = expand_box(np.asarray(box, np.float64), margin, aspect)
    if rng is None:
        return c
    ls, dx, dy = rng.uniform(-1.0, 1.0, 3)
    f = np.exp(ls * np.log1p(scale_jitter))
    w, h = (c[2:] - c[:2]) * f
    ctr = (c[:2] + c[2:]) / 2 + np.array([dx, dy]) * centre_jitter * np.array([w, h])
    return np.array([ctr[0] - w / 2, ctr[1] - h / 2, ctr[0] + w / 2, ctr[1] + h / 2])


def crop_reach(box: np.ndarray, margin: float, aspect: float, scale_jitter: float, centre_jitter: float,
               out_width: int, image_size: tuple[int, int]) -> tuple[int, int, int, int]:
    """Integer pixel range ``(x0, y0, x1, y1)`` (x1, y1 exclusive) of the image that every
    :func:`training_crop_box` of ``box`` reads, its interpolation and anti-alias filter included.

    Cutting the frame to it first gives the same crop (up to rounding of the affine map) from
    far fewer cached pixels.
    """
    H, W = image_size
    c = expand_box(np.asarray(box, np.float64), margin, aspect)
    size = (c[2:] - c[:2]) * (1 + scale_jitter)
    half = size * (0.5 + centre_jitter)
    pad = np.ceil(4 * _antialias_sigma(out_width / size[0])) + 2  # blur radius (<= 4 sigma) + bilinear taps
    ctr = (c[:2] + c[2:]) / 2
    lo = np.floor(ctr - half - pad).astype(int)
    hi = np.ceil(ctr + half + pad).astype(int) + 1
    x0, y0 = int(np.clip(lo[0], 0, W - 1)), int(np.clip(lo[1], 0, H - 1))
    x1, y1 = int(np.clip(hi[0], x0 + 1, W)), int(np.clip(hi[1], y0 + 1, H))
    return x0, y0, x1, y1


def crop_frame(image: np.ndarray, K: np.ndarray, box: np.ndarray, out_hw: tuple[int, int], depth=None,
               conf=None, mask=None) -> dict:
    """Cut ``box`` out of a frame and resize it to ``out_hw`` (:func:`crop_and_resize`).

    The image is resampled bilinearly (anti-aliased when shrinking); depth, confidence and mask by
    nearest neighbour (no depth invented across object edges). Crop pixels outside the image repeat
    the image's edge pixels (as the single-image test crops do) and get depth 0, conf 0 and mask
    False: nothing was measured there.

    Args:
        image: (H, W, 3) uint8; K: (3, 3); box: (4,) pixel edges; depth, conf: optional (H, W)
            float32; mask: optional (H, W) bool.

    Returns:
        dict: ``image`` (h, w, 3) uint8, ``K`` (3, 3) float64 of the crop, ``inside`` (h, w) bool
        (pixels that come from the image), and ``depth``, ``conf``, ``mask`` (h, w) when given.
    """
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"crop_frame: expected image (H, W, 3), got {image.shape}")
    H, W = image.shape[:2]
    for name, x in (("depth", depth), ("conf", conf), ("mask", mask)):
        if x is not None and x.shape != (H, W):
            raise ValueError(f"crop_frame: expected {name} ({H}, {W}), got {x.shape}")
    img, Kc = crop_and_resize(image, box, out_hw, K)
    inside = crop_and_resize(np.ones((H, W), np.uint8), box, out_hw, K, nearest=True, fill=0)[0] > 0
    out = {"image": img, "K": Kc, "inside": inside}
    for name, x in (("depth", depth), ("conf", conf)):
        if x is not None:
            out[name] = crop_and_resize(x, box, out_hw, K, nearest=True, fill=0)[0]
    if mask is not None:
        out["mask"] = crop_and_resize(mask.astype(np.uint8), box, out_hw, K, nearest=True, fill=0)[0] > 0
    return out


def cloud_size(points: np.ndarray) -> float:
    """Diagonal of the cloud's 1st-99th percentile box (robust to stray points), cloud units."""
    lo, hi = np.percentile(np.asarray(points, np.float64), [1, 99], axis=0)
    return float(np.linalg.norm(hi - lo))


@dataclass
class ObjectCloud:
    """A fused object cloud with what :func:`object_mask` asks of it, built once per sequence.

    Attributes:
        points: (P, 3) world frame of the store; tree: its ``cKDTree``; hull: (F, 4) facet planes
            ``a x + b y + c z + d <= 0`` inside its convex hull (None when the cloud is flat);
        size: :func:`cloud_size`; lo, hi: (3,) its bounding box.
    """

    points: np.ndarray
    tree: cKDTree
    hull: np.ndarray | None
    size: float
    lo: np.ndarray
    hi: np.ndarray

    @classmethod
    def from_points(cls, points: np.ndarray) -> ObjectCloud:
        points = np.asarray(points, np.float64)
        if points.ndim != 2 or points.shape[1] != 3 or len(points) < 4:
            raise ValueError(f"ObjectCloud: expected points (P >= 4, 3), got {points.shape}")
        try:
            hull = ConvexHull(points).equations
        except QhullError:  # coplanar points: no volume to be inside of
            hull = None
        return cls(points, cKDTree(points), hull, cloud_size(points), points.min(0), points.max(0))


def _fill_holes(mask: np.ndarray) -> np.ndarray:
    """``mask`` with every region not connected to the border filled."""
    H, W = mask.shape
    canvas = np.zeros((H + 2, W + 2), np.uint8)
    canvas[1:-1, 1:-1] = mask
    cv2.floodFill(canvas, None, (0, 0), 2)
    return canvas[1:-1, 1:-1] != 2


def cloud_region(points: np.ndarray, K: np.ndarray, R: np.ndarray, T: np.ndarray,
                 image_size: tuple[int, int], close_px: int = 0, fill_holes: bool = True) -> np.ndarray:
    """(H, W) bool silhouette of the cloud in one frame: its points splatted to their pixels,
    closed (dilate, erode) so that the gaps between projected points fill, and its holes filled.

    Args:
        points: (P, 3) world frame; K (3, 3), R (3, 3), T (3,) the frame's camera.
        close_px: closing radius in pixels; 0 = from the point spacing (twice the mean spacing of
            the splatted pixels over their box, at least 1).
        fill_holes: fill enclosed holes (surfaces a fused cloud misses: a car's roof or a chair's
            seat seen at grazing angles; measured on 12-frame fused clouds: object-mask IoU
            0.74-0.92 without, 0.88-0.92 with, together with the hull test of :func:`object_mask`).
    """
    H, W = image_size
    uv, z = project(np.asarray(K, np.float64), transform_points(np.asarray(R, np.float64),
                                                                 np.asarray(T, np.float64), points))
    ij = np.round(uv[z > 0]).astype(np.int64)
    ij = ij[(ij[:, 0] >= 0) & (ij[:, 0] < W) & (ij[:, 1] >= 0) & (ij[:, 1] < H)]
    region = np.zeros((H, W), np.uint8)
    region[ij[:, 1], ij[:, 0]] = 1
    n = int(region.sum())
    if n == 0:
        return region.astype(bool)
    if close_px <= 0:
        vs, us = np.nonzero(region)
        area = (np.ptp(us) + 1) * (np.ptp(vs) + 1)
        close_px = max(1, int(np.ceil(2 * np.sqrt(area / n))))
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * close_px + 1, 2 * close_px + 1))
    # closing in a padded canvas: a silhouette touching the border must not erode away from it
    p = close_px + 1
    big = cv2.copyMakeBorder(region, p, p, p, p, cv2.BORDER_REPLICATE)
    out = cv2.morphologyEx(big, cv2.MORPH_CLOSE, k)[p:-p, p:-p] > 0
    return _fill_holes(out) if fill_holes else out


def object_mask(depth: np.ndarray, conf: np.ndarray, K: np.ndarray, R: np.ndarray, T: np.ndarray,
                cloud: ObjectCloud, threshold: float = 0.03, close_px: int = 0, stride: int = 1) -> np.ndarray:
    """(H, W) bool object mask of one frame from the reconstruction alone (no ground truth).

    A pixel is object when it lies inside the projected cloud (:func:`cloud_region`) and either has
    no depth (conf 0 or depth 0: holes on the object are kept), or its depth, back-projected to the
    world, lies within ``threshold x cloud.size`` of the cloud or inside the cloud's convex hull
    (parts the fused cloud misses). Inside the silhouette, depth far from the cloud and outside
    its hull is background seen between the object's parts (a chair's legs) or around its edge.

    Measured (oracle stores, 120x160, 12 frames, median IoU with the true masks): 0.97-0.99 with
    the generator's cloud, 0.88-0.92 with the cloud fused from the same 12 depth maps.

    Args:
        depth: (H, W) z-depth in the cloud's unit; conf: (H, W), 0 = no depth.
        K (3, 3), R (3, 3), T (3,): the frame's camera (world to camera).
        cloud: the sequence's fused cloud (:meth:`ObjectCloud.from_points`).
        threshold: distance to the cloud, as a fraction of the cloud's size.
        close_px: :func:`cloud_region`'s closing radius (0 = from the point spacing).
        stride: the depth test runs on every ``stride``-th pixel in each direction and each result
            holds for its ``stride x stride`` block (the nearest-neighbour queries dominate the cost;
            a mask used at a crop ``stride`` times smaller loses nothing).
    """
    if stride < 1:
        raise ValueError(f"object_mask: stride must be >= 1, got {stride}")
    H, W = depth.shape
    if conf.shape != (H, W):
        raise ValueError(f"object_mask: expected conf ({H}, {W}), got {conf.shape}")
    region = cloud_region(cloud.points, K, R, T, (H, W), close_px)
    has_depth = (conf > 0) & (depth > 0) & np.isfinite(depth)
    # the depth test on the pixels of a stride grid; the silhouette's box bounds the back-projection
    # (the whole map costs ~20 ms at 120x160)
    query = np.zeros((H, W), bool)
    query[::stride, ::stride] = True
    query &= region & has_depth
    if not query.any():
        return region
    vs, us = np.nonzero(query)
    y0, y1, x0, x1 = vs.min(), vs.max() + 1, us.min(), us.max() + 1
    X = depth_to_points(depth[y0:y1, x0:x1].astype(np.float64),
                        crop_intrinsics(np.asarray(K, np.float64), x0, y0))[query[y0:y1, x0:x1]]
    X = transform_points(*invert_pose(np.asarray(R, np.float64), np.asarray(T, np.float64)), X)
    d, _ = cloud.tree.query(X, k=1, distance_upper_bound=threshold * cloud.size)
    keep = np.isfinite(d)
    if cloud.hull is not None and not keep.all():  # the hull test only where the distance test failed
        far = np.flatnonzero(~keep)
        far = far[((X[far] >= cloud.lo) & (X[far] <= cloud.hi)).all(axis=1)]  # outside the box: outside
        keep[far] = (X[far] @ cloud.hull[:, :3].T + cloud.hull[:, 3] <= 0).all(axis=1)
    near = np.zeros((H, W), bool)
    near[query] = keep
    if stride > 1:  # each grid result holds for its block (a grid pixel without depth test: kept)
        grid = near[::stride, ::stride] | ~query[::stride, ::stride]
        near = np.repeat(np.repeat(grid, stride, 0), stride, 1)[:H, :W]
    return region & (~has_depth | near)


def random_texture(rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    """(height, width, 3) uint8 random background texture: smooth colour blobs of a random scale
    (a coarse random grid upsampled bicubically) plus pixel noise of a random strength."""
    cells = rng.integers(2, 17, size=2)  # coarse grid: (rows, cols)
    base = rng.uniform(0, 255, size=(int(cells[0]), int(cells[1]), 3)).astype(np.float32)
    tex = cv2.resize(base, (width, height), interpolation=cv2.INTER_CUBIC)
    tex += rng.normal(0.0, rng.uniform(0.0, 30.0), size=tex.shape).astype(np.float32)
    return np.clip(np.rint(tex), 0, 255).astype(np.uint8)


def composite(image: np.ndarray, mask: np.ndarray, background: np.ndarray) -> np.ndarray:
    """``image`` (h, w, 3) where ``mask`` (h, w) is True, ``background`` (h, w, 3) elsewhere (a new array)."""
    if mask.shape != image.shape[:2] or background.shape != image.shape:
        raise ValueError(f"composite: expected mask {image.shape[:2]} and background {image.shape}, "
                         f"got {mask.shape}, {background.shape}")
    return np.where(mask[..., None], image, background)
