"""A reconstructed store -> nerfstudio ``transforms.json`` / COLMAP text model.

Both formats put pixel centres at +0.5 (COLMAP; nerfstudio and instant-ngp take COLMAP's ``cx, cy``
unchanged), so ``cx, cy`` are shifted at the boundary. nerfstudio's ``transform_matrix`` is
camera-to-world with OpenGL camera axes; COLMAP's ``images.txt`` holds the world-to-camera
quaternion ``qw qx qy qz`` and translation. Cameras stay in the store's world frame and units.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from vpdr.geometry.camera import opencv_to_colmap_intrinsics
from vpdr.geometry.conventions import rotation_to_colmap_qvec, w2c_to_opengl_c2w
from vpdr.io import open_store
from vpdr.io import sequence as seqio

log = logging.getLogger(__name__)

IMAGES = "images"


def _load(store_path):
    s = open_store(store_path)
    if len(s) == 0:
        reason = s.attrs.get("quality", {}).get("failure", "no frames")
        raise ValueError(
            f"{store_path}: the store holds no cameras (reconstruction failed: {reason}); nothing to export"
        )
    P = s.poses()
    H, W = s["images"].shape[1:3]
    return s, P, H, W


def _write_images(s, P, out: Path) -> list[str]:
    out.mkdir(parents=True, exist_ok=True)
    names = []
    for i, fid in enumerate(P["frame_ids"]):
        name = seqio.frame_name(int(fid))
        seqio.write_rgb(out / name, np.asarray(s["images"][i]))
        names.append(name)
    return names


def export_transforms_json(store_path, out_dir, write_images: bool = True) -> Path:
    """Write ``out_dir/transforms.json`` (nerfstudio / instant-ngp) and ``out_dir/images/*.png``.

    Intrinsics are written once at the top level when all frames share them, else per frame.
    Frames are named by their source frame number (``images/000123.png``).

    Returns:
        the path of ``transforms.json``.
    """
    s, P, H, W = _load(store_path)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    names = (
        _write_images(s, P, out_dir / IMAGES)
        if write_images
        else [seqio.frame_name(int(f)) for f in P["frame_ids"]]
    )
    Kc = opencv_to_colmap_intrinsics(np.asarray(P["K"], np.float64))
    M = w2c_to_opengl_c2w(P["R"], P["T"])

    def intr(K):
        return {
            "fl_x": float(K[0, 0]),
            "fl_y": float(K[1, 1]),
            "cx": float(K[0, 2]),
            "cy": float(K[1, 2]),
            "w": int(W),
            "h": int(H),
        }

    shared = bool(np.abs(Kc - Kc[0]).max() < 1e-9)
    d = {
        "camera_model": "OPENCV",
        **(intr(Kc[0]) if shared else {}),
        "k1": 0.0,
        "k2": 0.0,
        "p1": 0.0,
        "p2": 0.0,
        "vpdr_units": s.units,
        "frames": [],
    }
    for i, name in enumerate(names):
        f = {
            "file_path": f"{IMAGES}/{name}",
            "transform_matrix": M[i].tolist(),
            "vpdr_frame_id": int(P["frame_ids"][i]),
        }
        if not shared:
            f.update(intr(Kc[i]))
        d["frames"].append(f)
    path = out_dir / "transforms.json"
    path.write_text(json.dumps(d, indent=2) + "\n")
    log.info("%s: %d cameras -> %s", store_path, len(names), path)
    return path


def export_colmap_text(
    store_path,
    out_dir,
    points: np.ndarray | None = None,
    colors: np.ndarray | None = None,
    write_images: bool = False,
) -> Path:
    """Write a COLMAP text model (``cameras.txt``, ``images.txt``, ``points3D.txt``) into ``out_dir``.

    Args:
        store_path: a reconstructed store.
        out_dir: model folder (created).
        points: optional (P, 3) points (store units) for ``points3D.txt`` (without tracks); default empty.
        colors: optional (P, 3) uint8 colours of ``points``.
        write_images: also write the frames to ``out_dir/images``.

    Returns:
        ``out_dir``. One PINHOLE camera per distinct K; image names ``000123.png`` (source frame).
    """
    s, P, H, W = _load(store_path)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    names = (
        _write_images(s, P, out_dir / IMAGES)
        if write_images
        else [seqio.frame_name(int(f)) for f in P["frame_ids"]]
    )
    Kc = opencv_to_colmap_intrinsics(np.asarray(P["K"], np.float64))
    cam_ids, cams = [], []
    for K in Kc:
        for j, K2 in enumerate(cams):
            if np.abs(K - K2).max() < 1e-9:
                cam_ids.append(j + 1)
                break
        else:
            cams.append(K)
            cam_ids.append(len(cams))
    lines = [
        "# Camera list with one line of data per camera:",
        "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]",
        f"# Number of cameras: {len(cams)}",
    ]
    lines += [
        f"{j + 1} PINHOLE {W} {H} " + " ".join(repr(float(x)) for x in (K[0, 0], K[1, 1], K[0, 2], K[1, 2]))
        for j, K in enumerate(cams)
    ]
    (out_dir / "cameras.txt").write_text("\n".join(lines) + "\n")

    q = rotation_to_colmap_qvec(P["R"])
    T = np.asarray(P["T"], np.float64)
    lines = [
        "# Image list with two lines of data per image:",
        "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME",
        "#   POINTS2D[] as (X, Y, POINT3D_ID)",
        f"# Number of images: {len(names)}",
    ]
    for i, name in enumerate(names):
        vals = " ".join(repr(float(x)) for x in (*q[i], *T[i]))
        lines += [f"{i + 1} {vals} {cam_ids[i]} {name}", ""]
    (out_dir / "images.txt").write_text("\n".join(lines) + "\n")

    lines = [
        "# 3D point list with one line of data per point:",
        "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)",
    ]
    if points is not None:
        pts = np.asarray(points, np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"points: expected (P, 3), got {pts.shape}")
        rgb = np.full((len(pts), 3), 128, np.uint8) if colors is None else np.asarray(colors, np.uint8)
        lines += [
            f"{k + 1} {p[0]!r} {p[1]!r} {p[2]!r} {c[0]} {c[1]} {c[2]} 0.0"
            for k, (p, c) in enumerate(zip(pts.tolist(), rgb.tolist(), strict=True))
        ]
    (out_dir / "points3D.txt").write_text("\n".join(lines) + "\n")
    log.info("%s: %d cameras -> COLMAP text model %s", store_path, len(names), out_dir)
    return out_dir
