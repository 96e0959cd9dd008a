"""Single-image prediction with a trained VpDR-Net (paper sec. 3): viewpoint, depth, point clouds.

:func:`predict_images` runs the network on a batch of images and returns, per image, the absolute
viewpoint with its confidences, the depth map with its Laplace sigma, the partial cloud P_hat (the
back-projected depth points Phi_pcl sees, chosen by the test-time leave-out) and the completed cloud
C_tau, each in the camera frame and in the network's global (category) frame.
:func:`write_prediction` writes one image's result as files; :func:`predict_files` predicts many
image files in batches, writing each one's files and one summary (the ``vpdr predict`` CLI,
vpdr/cli.py), skipping and reporting the images it cannot predict; :func:`read_boxes` reads their
object boxes from a JSON or CSV file.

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

import csv
import json
import logging
import os
from pathlib import Path

import cv2
import numpy as np
import open3d as o3d
import torch

from vpdr.data.crops import crop_frame, expand_box, whole_image_box
from vpdr.data.pairs import frame_to_input
from vpdr.geometry import intrinsics_matrix, scale_intrinsics, transform_points
from vpdr.io.sequence import read_rgb, write_depth_png
from vpdr.log import progress
from vpdr.losses import completed_cloud

log = logging.getLogger(__name__)

DEPTH_PNG_SCALE = 1000.0
"""16-bit depth PNGs store round(1000 x value): millimetres when network units are metres (the
project's depth-PNG convention, :func:`vpdr.io.sequence.read_depth_png` reads them back), values
clipped to 65535 (65.5 units)."""

DEFAULT_FOV_DEG = 60.0
PCL_INPUTS = ("depth", "sigma_depth", "R", "T", "hc")  # what VpDRNet.complete_pointcloud reads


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
        seed: seed of each image's leave-out draw (an image's results depend on it and on the image
            only, not on ``batch`` nor on the other images).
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
            # one leave-out draw per image, seeded with `seed` alone: an image's clouds do not depend
            # on the batch size nor on the images that share its batch
            Kb = torch.stack(K_net[i0:])
            parts = [model.complete_pointcloud({k: out[k][j:j + 1] for k in PCL_INPUTS}, Kb[j:j + 1],
                                               n_points=n_points or c.pcl_points_test,
                                               generator=torch.Generator().manual_seed(seed))
                     for j in range(len(x))]
            out.update({k: torch.cat([p[k] for p in parts]) for k in ("S", "delta", "P_global")})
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


# --- many image files -------------------------------------------------------------------------

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
"""Files taken from a folder of images (OpenCV reads them)."""

SUMMARY_CSV, SUMMARY_JSON = "summary.csv", "summary.json"
BOX_HEADER = ("image", "x0", "y0", "x1", "y1")
SUMMARY_COLUMNS = (
    "image", "name", "status", "reason", "width", "height", "box_x0", "box_y0", "box_x1", "box_y1",
    *(f"R{i}{j}" for i in range(3) for j in range(3)), "T_x", "T_y", "T_z", "sigma_R", "sigma_T",
    "depth_median", "sigma_depth_median", "n_cloud_points", "files",
)
"""One row per input image: ``status`` ``ok`` or ``failed`` (``reason`` says why); the box as given
(corner coordinates); R, T world-to-camera in the global frame and sigma_R, sigma_T as in
``<name>_viewpoint.json``; medians of the depth map and its sigma (network units); the number of
points of C_tau (empty for a stage-1 checkpoint); the files written, space-separated."""


def check_box(values) -> np.ndarray:
    """An object box ``(x0, y0, x1, y1)`` in corner coordinates ((0, 0) the image's top-left corner,
    (W, H) its bottom-right) -> (4,) float64. Raises ValueError unless it is 4 finite numbers with
    x1 > x0 and y1 > y0."""
    try:
        b = np.asarray(values, np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"box {values!r}: expected 4 numbers x0 y0 x1 y1") from None
    if b.shape != (4,) or not np.isfinite(b).all():
        raise ValueError(f"box {values!r}: expected 4 finite numbers x0 y0 x1 y1")
    if b[2] <= b[0] or b[3] <= b[1]:
        raise ValueError(f"box {b.tolist()}: expected x1 > x0 and y1 > y0 (top-left corner, then bottom-right)")
    return b


def read_boxes(path) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Object boxes of many images from a JSON or CSV file.

    - ``.json``: ``{"<image>": [x0, y0, x1, y1], ...}``;
    - ``.csv``: rows ``image,x0,y0,x1,y1`` (the header row ``image,x0,y0,x1,y1`` optional; empty
      lines and ``#`` comments skipped).

    ``<image>`` is the image's file name (``img_001.jpg``) or its stem (``img_001``); coordinates
    are corner coordinates as for :func:`check_box` (as ``vpdr predict --box``).

    Returns:
        ``(boxes, errors)``: name -> (4,) float64 box, and name -> why its entry is unusable (not 4
        numbers, x1 <= x0, given twice; the image is then reported and skipped, the others go on).

    Raises:
        ValueError naming the file when the file as a whole cannot be read.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: boxes file not found")
    boxes: dict[str, np.ndarray] = {}
    errors: dict[str, str] = {}
    where: dict[str, str] = {}

    def add(name: str, values, at: str) -> None:
        if name in where:
            errors[name] = f"{path}: {name!r} given twice ({where[name]} and {at})"
            boxes.pop(name, None)
            return
        where[name] = at
        try:
            boxes[name] = check_box(values)
        except ValueError as e:
            errors[name] = f"{path} {at}: {e}"

    if path.suffix.lower() == ".json":
        try:
            d = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise ValueError(f"{path}: not valid JSON ({e})") from e
        if not isinstance(d, dict):
            raise ValueError(f'{path}: expected an object {{"<image>": [x0, y0, x1, y1], ...}}, '
                             f"got a {type(d).__name__}")
        for name, values in d.items():
            add(str(name), values, f"entry {name!r}")
    elif path.suffix.lower() == ".csv":
        with path.open(newline="") as f:
            rows = [(i, r) for i, r in enumerate(csv.reader(f), start=1)
                    if r and any(x.strip() for x in r) and not r[0].lstrip().startswith("#")]
        if rows and tuple(x.strip().lower() for x in rows[0][1]) == BOX_HEADER:
            rows = rows[1:]
        for line, r in rows:
            r = [x.strip() for x in r]
            if len(r) != 5:
                errors[r[0]] = f"{path} line {line}: expected 5 fields image,x0,y0,x1,y1, got {len(r)}"
                continue
            add(r[0], r[1:], f"line {line}")
    else:
        raise ValueError(f"{path}: boxes file must be .json or .csv, got {path.suffix or 'no suffix'!r}")
    return boxes, errors


def _box_entry(path: Path, boxes: dict, errors: dict):
    """The box given for an image file (by its file name, else its stem), or None."""
    for key in (path.name, path.stem):
        if key in errors:
            raise ValueError(errors[key])
        if key in boxes:
            return boxes[key]
    return None


def check_unique_stems(paths) -> None:
    """Outputs are named by the image's stem: raise ValueError naming the files that share one."""
    by_stem: dict[str, list[str]] = {}
    for p in map(Path, paths):
        by_stem.setdefault(p.stem, []).append(str(p))
    dup = {s: v for s, v in by_stem.items() if len(v) > 1}
    if dup:
        raise ValueError("input images share a name stem, their outputs would collide: "
                         + "; ".join(" and ".join(v) for v in dup.values())
                         + " (predict them into separate --out folders)")


def checkpoint_units(ck: dict) -> str:
    """The length unit of a checkpoint's outputs."""
    metric = ck.get("metric")
    if metric and all(metric):
        return "metres (trained on metric RGBD sequences)"
    return "network units (arbitrary, consistent across the category)"


def _summary_numbers(pred: dict) -> dict:
    row = {f"R{i}{j}": float(pred["R"][i, j]) for i in range(3) for j in range(3)}
    row.update({f"T_{a}": float(v) for a, v in zip("xyz", pred["T"], strict=True)})
    row.update(sigma_R=float(pred["sigma_R"]), sigma_T=float(pred["sigma_T"]))
    if "depth" in pred:
        row.update(depth_median=float(np.median(pred["depth"])),
                   sigma_depth_median=float(np.median(pred["sigma_depth"])))
    if "cloud_camera" in pred:
        row["n_cloud_points"] = len(pred["cloud_camera"])
    return row


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f"{path.name}.tmp-{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_summary(rows: list[dict], out_dir, meta: dict) -> list[Path]:
    """``out_dir/summary.csv`` (:data:`SUMMARY_COLUMNS`, one row per input image) and
    ``out_dir/summary.json`` (``meta``, the counts and the same rows); returns the two paths."""
    import io

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=SUMMARY_COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: "" if r.get(k) is None else r[k] for k in SUMMARY_COLUMNS})
    n_ok = sum(r["status"] == "ok" for r in rows)
    doc = {**meta, "n_images": len(rows), "n_predicted": n_ok, "n_failed": len(rows) - n_ok,
           "rows": [{k: r.get(k) for k in SUMMARY_COLUMNS} for r in rows]}
    paths = [out_dir / SUMMARY_CSV, out_dir / SUMMARY_JSON]
    _write_atomic(paths[0], buf.getvalue())
    _write_atomic(paths[1], json.dumps(doc, indent=1) + "\n")
    return paths


def predict_files(model, ck: dict, paths, out_dir, *, checkpoint=None, boxes: dict | None = None,
                  box_errors: dict | None = None, intrinsics: dict | None = None, focal: float | None = None,
                  tau: float = 0.5, seed: int = 0, batch: int = 16, fuse: bool = False) -> list[dict]:
    """Predict many image files, ``batch`` at a time, with a progress bar (on a terminal).

    Writes, per image, :func:`write_prediction`'s files named by the file's stem, and
    :func:`write_summary`'s ``summary.csv`` / ``summary.json`` in ``out_dir``. An image that cannot
    be predicted (unreadable, of another size than ``intrinsics``, its box unusable or outside the
    image) is logged with the reason, gets a ``failed`` row, and the others go on.

    Args:
        model, ck: :func:`vpdr.train.checkpoint.load_model`'s network and checkpoint dict (its
            ``stage``: clouds only for stage 2; ``K_train``: intrinsics assumed without
            ``intrinsics``/``focal``; ``input``: the object-crop margin).
        paths: image files; their stems must differ (the outputs are named by them).
        out_dir: output folder (created).
        checkpoint: the checkpoint's path, recorded in the outputs.
        boxes, box_errors: :func:`read_boxes`'s result, or None (whole images).
        intrinsics: :func:`vpdr.io.sequence.read_intrinsics` of all the images, or None.
        focal: focal length (pixels) of every image as given, principal point at its centre, or None.
        tau, seed: as :func:`predict_images`; batch: images read and run at once.
        fuse: also write ``<stem>_cloud_fused.ply``.

    Returns:
        the summary rows (:data:`SUMMARY_COLUMNS`), in the order of ``paths``.
    """
    from tqdm.contrib.logging import logging_redirect_tqdm

    paths = [Path(p) for p in paths]
    check_unique_stems(paths)
    boxes, box_errors = boxes or {}, box_errors or {}
    stage = ck.get("stage")
    clouds = stage == 2
    if not clouds:
        log.warning("%s: a stage-%s checkpoint (Phi_pcl not trained): no point clouds are written", checkpoint, stage)
    K_default = np.asarray(ck["K_train"], np.float64) if "K_train" in ck else None
    views = ck.get("input", {"object_crop": False, "crop_margin": 1.1})
    meta = {"checkpoint": str(checkpoint), "stage": stage, "units": checkpoint_units(ck), "tau": tau, "seed": seed}
    rows: list[dict] = []
    unboxed = []

    def fail(row: dict, reason: str) -> None:
        row.update(status="failed", reason=reason)
        log.warning("%s: %s; skipped", row["image"], reason)

    with logging_redirect_tqdm(), progress(None, total=len(paths), desc="predict", unit="image") as bar:
        for i0 in range(0, len(paths), batch):
            todo = []  # (row, image, K or None, box in pixel edges or None)
            for p in paths[i0:i0 + batch]:
                row = {"image": str(p), "name": p.stem, "status": "ok", "reason": ""}
                rows.append(row)
                try:
                    im = read_rgb(p)
                except ValueError:
                    fail(row, "unreadable image (not an image file, or truncated)")
                    continue
                H, W = im.shape[:2]
                row.update(width=W, height=H)
                K = None
                if intrinsics is not None:
                    if (H, W) != (intrinsics["height"], intrinsics["width"]):
                        fail(row, f"image is {W}x{H} but the given intrinsics are for "
                                  f"{intrinsics['width']}x{intrinsics['height']}")
                        continue
                    K = intrinsics["K"]
                elif focal is not None:
                    K = intrinsics_matrix(focal, focal, (W - 1) / 2, (H - 1) / 2)
                try:
                    box = _box_entry(p, boxes, box_errors)
                except ValueError as e:
                    fail(row, str(e))
                    continue
                if box is not None:
                    row.update(zip(("box_x0", "box_y0", "box_x1", "box_y1"), map(float, box), strict=True))
                    if box[0] >= W or box[1] >= H or box[2] <= 0 or box[3] <= 0:
                        fail(row, f"box {box.tolist()} lies outside the {W}x{H} image")
                        continue
                    box = box - 0.5  # corner coordinates -> vpdr's pixel edges (pixel centres at integers)
                elif boxes or views["object_crop"]:
                    unboxed.append(p.name)
                todo.append((row, im, K, box))
            _predict_batch(model, todo, K_default, views, clouds, tau, seed, fuse, out_dir, meta, fail)
            bar.update(min(batch, len(paths) - i0))
    if unboxed and (boxes or views["object_crop"]):
        why = " (it was trained on object crops)" if views["object_crop"] else ""
        log.warning("%d image(s) without a box are shown whole to %s%s: %s", len(unboxed), checkpoint, why,
                    ", ".join(unboxed[:5]) + (" ..." if len(unboxed) > 5 else ""))
    names = {k for p in paths for k in (p.name, p.stem)}
    unused = sorted((set(boxes) | set(box_errors)) - names)
    if unused:
        log.warning("boxes given for %d image(s) not among the inputs: %s", len(unused),
                    ", ".join(unused[:5]) + (" ..." if len(unused) > 5 else ""))
    write_summary(rows, out_dir, meta)
    n_ok = sum(r["status"] == "ok" for r in rows)
    log.info("predicted %d of %d image(s) into %s (%s)", n_ok, len(rows), out_dir, SUMMARY_CSV)
    return rows


def _predict_batch(model, todo, K_default, views, clouds, tau, seed, fuse, out_dir, meta, fail) -> None:
    """predict_images on one batch of checked images and write their files; a batch the network
    refuses is retried image by image, so that one image's error names only that image."""
    if not todo:
        return
    groups = [todo]
    while groups:
        group = groups.pop(0)
        Ks = [k for _, _, k, _ in group]
        try:
            preds = predict_images(
                model, [im for _, im, _, _ in group], None if Ks[0] is None else np.stack(Ks),
                K_default=K_default, tau=tau, seed=seed, completion=clouds, batch=len(group),
                boxes=None if all(b is None for *_, b in group) else
                np.stack([np.full(4, np.nan) if b is None else b for *_, b in group]),
                crop_margin=float(views["crop_margin"]))
        except ValueError as e:
            if len(group) > 1:
                groups += [[t] for t in group]
                continue
            fail(group[0][0], str(e))
            continue
        for (row, *_), pred in zip(group, preds, strict=True):
            files = write_prediction(pred, out_dir, row["name"], fuse=fuse, clouds=clouds,
                                     meta={**meta, "image": row["image"]})
            row.update(_summary_numbers(pred), files=" ".join(f.name for f in files))
            log.debug("%s: wrote %s", row["image"], row["files"])
