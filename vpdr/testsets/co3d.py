"""CO3D / CO3Dv2 category folders: ``frame_annotations.jgz``, ``sequence_annotations.jgz``, frames.

::

    <folder>/frame_annotations.jgz      gzipped JSON list, per frame: sequence_name, frame_number,
                                        image {path, size [H, W]}, mask {path, bounding_box_xywh
                                        (optional)}, viewpoint {R, T, focal_length,
                                        principal_point, intrinsics_format}
    <folder>/sequence_annotations.jgz   per sequence: sequence_name, point_cloud {path}
    <folder>/<sequence>/images/frame000001.jpg, masks/frame000001.png, pointcloud.ply

Paths inside the annotations are relative to the dataset root, the folder above the category
folder (``car/106_12648_23157/images/frame000001.jpg``). Cameras are PyTorch3D's
(:func:`vpdr.geometry.benchmark_cameras.pytorch3d_ndc_to_opencv`; CO3Dv2 ``ndc_isotropic``, CO3D
v1 ``ndc_norm_image_bounds``), in each sequence's own world frame and units, as is its
``pointcloud.ply``. Depth maps are not read (they are COLMAP's, in the sequence's units).

Used twice: as a single-image test set (:func:`read_co3d`: every annotated frame is a test
image, the sequence is its instance; the single-image protocol's absolute errors need the
sequences in one common frame, as the synthetic set written by :func:`write_co3d` is) and as
training captures (:func:`co3d_sequence_cameras`, the ``co3d`` layout of :mod:`vpdr.ingest`).
"""

from __future__ import annotations

import gzip
import json
import shutil
from pathlib import Path

import cv2
import numpy as np

from vpdr.geometry.benchmark_cameras import NDC_FORMATS, opencv_to_pytorch3d_ndc, pytorch3d_ndc_to_opencv
from vpdr.testsets.records import AnnotatedImage, FolderTestSet, as_matrix, check_camera, read_cloud

FRAME_ANNOTATIONS = "frame_annotations.jgz"
SEQUENCE_ANNOTATIONS = "sequence_annotations.jgz"
POINTCLOUD = "pointcloud.ply"


def read_jgz(path) -> list:
    """A gzipped JSON list (CO3D's ``.jgz``)."""
    path = Path(path)
    try:
        with gzip.open(path, "rt", encoding="utf-8") as f:
            data = json.load(f)
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: missing") from None
    except (OSError, EOFError, json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: not a gzipped JSON file ({e})") from None
    if not isinstance(data, list):
        raise ValueError(f"{path}: expected a JSON list (one entry per frame or sequence)")
    return data


def write_jgz(path, data: list) -> None:
    with gzip.open(path, "wt", encoding="utf-8") as f:
        json.dump(data, f)


def resolve(folder: Path, rel: str) -> Path:
    """A path of the annotations: relative to the dataset root (the folder above ``folder``), or,
    for a category folder moved on its own, to ``folder`` with or without its first component."""
    rel = Path(rel)
    for p in (folder.parent / rel, folder / rel, folder / Path(*rel.parts[1:]) if len(rel.parts) > 1 else None):
        if p is not None and p.exists():
            return p
    return folder.parent / rel


def frame_camera(frame: dict):
    """(K, R, T, (H, W)) of one frame annotation, OpenCV convention (ValueError naming the field)."""
    vp, image = frame.get("viewpoint"), frame.get("image")
    if not isinstance(vp, dict):
        raise ValueError("no viewpoint (camera) annotation")
    if not isinstance(image, dict) or "size" not in image:
        raise ValueError("image.size [H, W] missing")
    hw = tuple(int(x) for x in as_matrix(image["size"], (2,), "image.size"))
    missing = [k for k in ("R", "T", "focal_length", "principal_point") if k not in vp]
    if missing:
        raise ValueError(f"viewpoint lacks {', '.join(missing)}")
    fmt = vp.get("intrinsics_format", "ndc_norm_image_bounds")  # PyTorch3D's default for the field
    if fmt not in NDC_FORMATS:
        raise ValueError(f"viewpoint.intrinsics_format: expected one of {NDC_FORMATS}, got {fmt!r}")
    R = as_matrix(vp["R"], (3, 3), "viewpoint.R")
    K, R, T = pytorch3d_ndc_to_opencv(R, as_matrix(vp["T"], (3,), "viewpoint.T"),
                                      as_matrix(vp["focal_length"], (2,), "viewpoint.focal_length"),
                                      as_matrix(vp["principal_point"], (2,), "viewpoint.principal_point"), hw, fmt)
    return (*check_camera(K, R, T), hw)


def _box_xywh_to_edges(b) -> np.ndarray:
    x, y, w, h = as_matrix(b, (4,), "mask.bounding_box_xywh")  # first column / row, width / height in pixels
    return np.array([x - 0.5, y - 0.5, x + w - 0.5, y + h - 0.5])


def read_co3d(folder) -> FolderTestSet:
    """Read a CO3D category folder as a test set (module docstring); bad frames go to ``errors``."""
    folder = Path(folder)
    path = folder / FRAME_ANNOTATIONS
    frames = read_jgz(path)
    out = FolderTestSet(format="co3d", root=folder, units="SfM units")
    for i, f in enumerate(frames):
        f = f if isinstance(f, dict) else {}
        name = f"{path}: image {f.get('sequence_name', '?')}/{f.get('frame_number', i)}"
        try:
            if "sequence_name" not in f or not isinstance(f.get("image"), dict) or "path" not in f["image"]:
                raise ValueError("expected sequence_name and image.path")
            K, R, T, hw = frame_camera(f)
            m = f.get("mask") if isinstance(f.get("mask"), dict) else {}
            box = m.get("bounding_box_xywh")
            out.images.append(AnnotatedImage(
                name=name, image=resolve(folder, f["image"]["path"]), K=K, R=R, T=T, instance=str(f["sequence_name"]),
                box=None if box is None else _box_xywh_to_edges(box),
                mask=resolve(folder, m["path"]) if m.get("path") else None,
                box_from_mask=box is None and bool(m.get("path")), image_hw=hw))
        except ValueError as e:
            out.errors.append(f"{name}: {e}")
    seqs = {}
    if (folder / SEQUENCE_ANNOTATIONS).is_file():
        for s in read_jgz(folder / SEQUENCE_ANNOTATIONS):
            pc = s.get("point_cloud") if isinstance(s, dict) else None
            if isinstance(pc, dict) and pc.get("path"):
                seqs[str(s.get("sequence_name"))] = resolve(folder, pc["path"])
            if isinstance(s, dict) and s.get("category") and out.category is None:
                out.category = str(s["category"])
    for inst in sorted({r.instance for r in out.images}):
        cloud = seqs.get(inst, folder / inst / POINTCLOUD)
        if cloud.is_file():
            out.clouds[inst] = cloud
    return out


def _image_hw(r: AnnotatedImage) -> tuple[int, int]:
    if r.image_hw is not None:
        return r.image_hw
    im = cv2.imread(str(r.image), cv2.IMREAD_UNCHANGED)
    if im is None:
        raise ValueError(f"{r.image}: unreadable image")
    return im.shape[:2]


def write_co3d(ts: FolderTestSet, out, category: str, intrinsics_format: str = "ndc_isotropic") -> None:
    """Write ``ts`` as a CO3D category folder ``out`` (one sequence per instance).

    Frames keep the test set's order in ``frame_annotations.jgz``; images and masks are copied
    (``<sequence>/images/frame000000<ext>``), clouds written as ``<sequence>/pointcloud.ply``. An image
    without a box gets the whole image as ``mask.bounding_box_xywh`` (read back: used whole).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    seq_of = {i: str(i).replace("/", "_") for i in {r.instance for r in ts.images}}
    seq_of[None] = "sequence"
    counters: dict[str, int] = {}
    frames = []
    for r in ts.images:
        seq = seq_of[r.instance]
        n = counters[seq] = counters.get(seq, -1) + 1
        for sub in ("images", "masks"):
            (out / seq / sub).mkdir(parents=True, exist_ok=True)
        rel = f"{seq}/images/frame{n:06d}{r.image.suffix}"
        shutil.copyfile(r.image, out / rel)
        H, W = _image_hw(r)
        Rp, Tp, focal, principal = opencv_to_pytorch3d_ndc(r.K, r.R, r.T, (H, W), intrinsics_format)
        box = r.box if r.box is not None else np.array([-0.5, -0.5, W - 0.5, H - 0.5])
        mask = {"path": None, "bounding_box_xywh": [float(box[0] + 0.5), float(box[1] + 0.5),
                                                    float(box[2] - box[0]), float(box[3] - box[1])]}
        if r.mask is not None:
            mrel = f"{seq}/masks/frame{n:06d}.png"
            shutil.copyfile(r.mask, out / mrel)
            mask["path"] = f"{out.name}/{mrel}"
        frames.append({
            "sequence_name": seq, "frame_number": n, "frame_timestamp": float(n),
            "image": {"path": f"{out.name}/{rel}", "size": [int(H), int(W)]}, "mask": mask,
            "viewpoint": {"R": Rp.tolist(), "T": Tp.tolist(), "focal_length": focal.tolist(),
                          "principal_point": principal.tolist(), "intrinsics_format": intrinsics_format},
            "meta": {}})
    sequences = []
    for inst, seq in sorted(seq_of.items(), key=lambda x: x[1]):
        if seq not in counters:
            continue
        s = {"sequence_name": seq, "category": category, "video": None, "point_cloud": None,
             "viewpoint_quality_score": None}
        if inst in ts.clouds:
            src = ts.clouds[inst]
            if src.suffix.lower() == ".ply":
                shutil.copyfile(src, out / seq / POINTCLOUD)
            else:  # a mesh: its surface samples
                from vpdr.reconstruct.fuse import write_ply

                write_ply(out / seq / POINTCLOUD, read_cloud(src))
            s["point_cloud"] = {"path": f"{out.name}/{seq}/{POINTCLOUD}", "quality_score": 1.0, "n_points": None}
        sequences.append(s)
    write_jgz(out / FRAME_ANNOTATIONS, frames)
    write_jgz(out / SEQUENCE_ANNOTATIONS, sequences)


def co3d_sequence_cameras(seq_dir) -> dict:
    """One CO3D sequence's frames and cameras, from ``frame_annotations.jgz`` in its parent folder.

    Returns:
        dict names (image files, by frame number), K (N, 3, 3), R, T (N, 3, 3), (N, 3)
        world-to-camera (the sequence's frame and units), frame_numbers (N,), sizes [(H, W)],
        masks (mask files or None).

    Raises:
        ValueError naming the annotation file and frame for a frame that cannot be read.
    """
    seq_dir = Path(seq_dir)
    path = seq_dir.parent / FRAME_ANNOTATIONS
    rows = []
    for f in read_jgz(path):
        if not isinstance(f, dict) or str(f.get("sequence_name")) != seq_dir.name:
            continue
        try:
            K, R, T, hw = frame_camera(f)
            image = resolve(seq_dir.parent, f["image"]["path"])
        except (ValueError, KeyError, TypeError) as e:
            raise ValueError(f"{path}: frame {seq_dir.name}/{f.get('frame_number')}: {e}") from None
        m = f.get("mask") if isinstance(f.get("mask"), dict) else {}
        rows.append((int(f.get("frame_number", 0)), image, K, R, T, hw,
                     resolve(seq_dir.parent, m["path"]) if m.get("path") else None))
    if not rows:
        raise ValueError(f"{path}: no frame of sequence {seq_dir.name!r} (sequence_name must be the folder's name)")
    rows.sort(key=lambda r: r[0])
    return {"names": [r[1] for r in rows], "K": np.stack([r[2] for r in rows]), "R": np.stack([r[3] for r in rows]),
            "T": np.stack([r[4] for r in rows]), "frame_numbers": np.array([r[0] for r in rows], np.int64),
            "sizes": [r[5] for r in rows], "masks": [r[6] for r in rows]}
