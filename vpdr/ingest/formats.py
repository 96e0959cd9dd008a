"""Readers of other tools' camera files into the project's ground-truth form.

Every reader returns a dict ``{"names": [str] (N), "K": (N, 3, 3), "R": (N, 3, 3), "T": (N, 3)}``
(world-to-camera, OpenCV axes and pixel centres) plus format-specific extras, so that the cameras
can be written with :func:`vpdr.io.sequence.write_cameras` for evaluation. Malformed files raise
``ValueError`` naming the file, the line and the fix.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from vpdr.geometry.camera import colmap_to_opencv_intrinsics, intrinsics_matrix
from vpdr.geometry.conventions import (
    c2w_to_w2c,
    colmap_qvec_to_rotation,
    middlebury_par_to_w2c,
    opengl_c2w_to_w2c,
)

SEVEN_SCENES_COLOR = re.compile(r"^frame-(\d+)\.color\.(png|jpg|jpeg)$", re.IGNORECASE)
SEVEN_SCENES_INTRINSICS = "camera-intrinsics.txt"
TRANSFORMS = "transforms.json"


def read_matrix_txt(path, shape: tuple[int, int]) -> np.ndarray:
    """A whitespace-separated matrix file (e.g. ``camera-intrinsics.txt``, ``*.pose.txt``)."""
    path = Path(path)
    try:
        M = np.loadtxt(path, dtype=np.float64, ndmin=2)
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: file missing") from None
    except ValueError as e:
        raise ValueError(f"{path}: not a whitespace-separated matrix of numbers ({e})") from None
    if M.shape != shape:
        raise ValueError(f"{path}: expected a {shape[0]}x{shape[1]} matrix, got {M.shape[0]}x{M.shape[1]}")
    if not np.all(np.isfinite(M)):
        raise ValueError(f"{path}: contains non-finite numbers (inf/nan); re-export the file")
    return M


def _check_rotation(path, R: np.ndarray, what: str) -> None:
    err = np.abs(R @ R.swapaxes(-1, -2) - np.eye(3)).max(axis=(-2, -1))
    det = np.linalg.det(R)
    bad = np.flatnonzero((err > 1e-3) | (det < 0))
    if len(bad):
        raise ValueError(
            f"{path}: {what} {int(bad[0])} is not a rotation (R R^T - I up to {err.max():.2g}, "
            f"det {det[bad[0]]:.3f}); is the file in another convention or transposed?"
        )


def seven_scenes_frames(folder) -> list[tuple[int, Path]]:
    """Sorted (frame number, colour file) pairs of a 7-Scenes / tsdf-fusion folder."""
    out = []
    for p in Path(folder).iterdir():
        m = SEVEN_SCENES_COLOR.match(p.name)
        if m:
            out.append((int(m.group(1)), p))
    return sorted(out)


def read_7scenes_poses(folder) -> dict:
    """Reference poses of a 7-Scenes / tsdf-fusion folder (``frame-NNNNNN.pose.txt`` camera-to-world).

    Returns:
        dict names, K (N,3,3) (from ``camera-intrinsics.txt``), R, T (metres), frame_numbers (N,).
    """
    folder = Path(folder)
    frames = seven_scenes_frames(folder)
    if not frames:
        raise ValueError(f"{folder}: no frame-NNNNNN.color.jpg/png files (not a 7-Scenes layout)")
    K = read_matrix_txt(folder / SEVEN_SCENES_INTRINSICS, (3, 3))
    Ms = []
    for num, p in frames:
        pose = folder / f"frame-{num:06d}.pose.txt"
        if not pose.exists():
            raise ValueError(
                f"{pose}: missing pose file of {p.name} (every frame needs one, or remove "
                "all pose files to ingest without reference poses)"
            )
        Ms.append(read_matrix_txt(pose, (4, 4)))
    M = np.stack(Ms)
    bad = np.flatnonzero(
        ~np.all(np.isfinite(M), axis=(1, 2)) | (np.abs(M[:, 3] - [0, 0, 0, 1]).max(1) > 1e-6)
    )
    if len(bad):
        raise ValueError(
            f"frame-{frames[bad[0]][0]:06d}.pose.txt in {folder}: last row must be 0 0 0 1 "
            "(a 4x4 camera-to-world matrix)"
        )
    _check_rotation(folder, M[:, :3, :3], "pose of frame")
    R, T = c2w_to_w2c(M)
    return {
        "names": [p.name for _, p in frames],
        "K": np.repeat(K[None], len(frames), 0),
        "R": R,
        "T": T,
        "frame_numbers": np.array([n for n, _ in frames], np.int64),
    }


def read_middlebury_par(path) -> dict:
    """Middlebury ``*_par.txt``: first line the count, then ``name k11..k33 r11..r33 t1 t2 t3``.

    Returns:
        dict names (image files, in the file's order), K, R, T (world-to-camera, OpenCV).
    """
    path = Path(path)
    lines = [ln.split() for ln in path.read_text().splitlines() if ln.strip()]
    if not lines:
        raise ValueError(f"{path}: empty camera file")
    if len(lines[0]) == 1:  # the count line
        try:
            count = int(lines[0][0])
        except ValueError:
            raise ValueError(
                f"{path}: first line must be the number of images, got {lines[0][0]!r}"
            ) from None
        lines = lines[1:]
        if count != len(lines):
            raise ValueError(f"{path}: first line announces {count} images but {len(lines)} lines follow")
    names, vals = [], []
    for i, parts in enumerate(lines):
        if len(parts) != 22:
            raise ValueError(
                f"{path}, camera line {i + 1}: expected 22 fields (name k11..k33 r11..r33 "
                f"t1 t2 t3), got {len(parts)}"
            )
        try:
            vals.append([float(x) for x in parts[1:]])
        except ValueError:
            raise ValueError(f"{path}, camera line {i + 1}: non-numeric field after the name") from None
        names.append(parts[0])
    K, R, T = middlebury_par_to_w2c(np.array(vals))
    _check_rotation(path, R, "camera line (0-based)")
    return {"names": names, "K": K, "R": R, "T": T}


def _transforms_K(d: dict, path: Path, where: str):
    try:
        fx = float(d["fl_x"])
        fy = float(d.get("fl_y", fx))
        w, h = int(d["w"]), int(d["h"])
        cx, cy = float(d.get("cx", w / 2)), float(d.get("cy", h / 2))
    except KeyError as e:
        raise ValueError(f"{path}: {where} lacks {e} (need fl_x, w, h; optional fl_y, cx, cy)") from None
    # nerfstudio / instant-ngp put pixel centres at +0.5 (COLMAP's convention, copied by colmap2nerf)
    K = colmap_to_opencv_intrinsics(intrinsics_matrix(fx, fy, cx, cy))
    dist = {k: float(d.get(k, 0.0)) for k in ("k1", "k2", "p1", "p2")}
    return K, w, h, dist


def read_transforms_json(path) -> dict:
    """nerfstudio / instant-ngp ``transforms.json`` (camera-to-world, OpenGL axes).

    Frames are sorted by file name (taken as temporal order). Per-frame intrinsics override the
    top-level ones.

    Returns:
        dict names (file paths relative to the json's folder), K, R, T (world-to-camera, OpenCV axes,
        the file's world frame and units), width, height, distortion (k1, k2, p1, p2 of the first
        frame), camera_model.
    """
    path = Path(path)
    try:
        d = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from None
    frames = d.get("frames")
    if not isinstance(frames, list) or not frames:
        raise ValueError(f"{path}: no 'frames' list (a nerfstudio/instant-ngp transforms.json has one)")
    frames = sorted(frames, key=lambda f: str(f.get("file_path", "")))
    names, Ks, Ms, sizes, dists = [], [], [], [], []
    for i, f in enumerate(frames):
        if "file_path" not in f or "transform_matrix" not in f:
            raise ValueError(f"{path}: frame {i} needs 'file_path' and 'transform_matrix'")
        M = np.asarray(f["transform_matrix"], dtype=np.float64)
        if M.shape not in ((4, 4), (3, 4)):
            raise ValueError(f"{path}: frame {f['file_path']}: transform_matrix must be 4x4, got {M.shape}")
        K, w, h, dist = _transforms_K({**d, **f}, path, f"frame {f['file_path']}")
        names.append(str(f["file_path"]))
        Ks.append(K)
        Ms.append(M[:3])
        sizes.append((w, h))
        dists.append(dist)
    M = np.stack(Ms)
    _check_rotation(path, M[:, :3, :3], "frame (sorted by file name)")
    R, T = opengl_c2w_to_w2c(M)
    return {
        "names": names,
        "K": np.stack(Ks),
        "R": R,
        "T": T,
        "width": sizes[0][0],
        "height": sizes[0][1],
        "sizes": sizes,
        "distortion": dists[0],
        "camera_model": d.get("camera_model", "OPENCV"),
    }


def read_colmap_text_model(model_dir) -> dict:
    """A COLMAP text model (``cameras.txt``, ``images.txt``) with PINHOLE-family cameras.

    Returns:
        dict names, K (OpenCV pixel centres), R, T (world-to-camera), image_ids, width, height
        (of each image's camera), sorted by image name.
    """
    model_dir = Path(model_dir)
    cams = {}
    for ln in (model_dir / "cameras.txt").read_text().splitlines():
        if not ln.strip() or ln.startswith("#"):
            continue
        p = ln.split()
        model, w, h, params = p[1], int(p[2]), int(p[3]), [float(x) for x in p[4:]]
        if model in ("SIMPLE_PINHOLE", "SIMPLE_RADIAL", "RADIAL"):
            f, cx, cy = params[:3]
            fx = fy = f
        elif model in ("PINHOLE", "OPENCV", "FULL_OPENCV"):
            fx, fy, cx, cy = params[:4]
        else:
            raise ValueError(f"{model_dir / 'cameras.txt'}: camera model {model} not supported")
        cams[int(p[0])] = (colmap_to_opencv_intrinsics(intrinsics_matrix(fx, fy, cx, cy)), w, h)
    rows = []
    lines = [ln for ln in (model_dir / "images.txt").read_text().splitlines() if not ln.startswith("#")]
    # images.txt alternates a pose line and a (possibly empty) 2D-points line
    for i in range(0, len(lines), 2):
        p = lines[i].split()
        if not p:
            continue
        if len(p) < 10:
            raise ValueError(
                f"{model_dir / 'images.txt'}: pose line '{lines[i]}' needs IMAGE_ID QW QX QY QZ "
                "TX TY TZ CAMERA_ID NAME"
            )
        rows.append((p[9], int(p[0]), np.array(p[1:5], float), np.array(p[5:8], float), int(p[8])))
    rows.sort()
    return {
        "names": [r[0] for r in rows],
        "image_ids": np.array([r[1] for r in rows]),
        "R": colmap_qvec_to_rotation(np.stack([r[2] for r in rows])),
        "T": np.stack([r[3] for r in rows]),
        "K": np.stack([cams[r[4]][0] for r in rows]),
        "width": [cams[r[4]][1] for r in rows],
        "height": [cams[r[4]][2] for r in rows],
    }
