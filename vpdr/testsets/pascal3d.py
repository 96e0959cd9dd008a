"""Pascal3D+ test sets: the toolbox's ``.mat`` records, images and CAD models.

::

    <folder>/Annotations/<class>_pascal/<image>.mat   record: filename, imgsize [W H D], objects(k):
                                                      class, bbox [x1 y1 x2 y2], viewpoint (azimuth,
                                                      elevation, theta, distance, focal, px, py,
                                                      viewport), cad_index, difficult
    <folder>/Images/<class>_pascal/<filename>
    <folder>/CAD/<class>/<NN>.off                     CAD model cad_index = NN (from 1)

Every object of the class with a continuous viewpoint (``distance > 0``) that is not marked
``difficult`` (the toolbox's evaluation leaves those out) is one test image, named
``<file.mat>: object <k>`` (MATLAB's 1-based k); its camera is the viewpoint converted by
:func:`vpdr.geometry.benchmark_cameras.pascal3d_viewpoint_to_opencv`, its box the ``bbox``, its
cloud the CAD model (sampled when loaded). Records come in the order of the sorted ``.mat`` names.
"""

from __future__ import annotations

import dataclasses
import logging
import shutil
from pathlib import Path

import cv2
import numpy as np
import scipy.io

from vpdr.geometry.benchmark_cameras import (
    box_edges_to_matlab,
    box_matlab_to_edges,
    opencv_to_pascal3d_viewpoint,
    pascal3d_viewpoint_to_opencv,
)
from vpdr.testsets.records import AnnotatedImage, FolderTestSet, check_camera

log = logging.getLogger(__name__)

ANNOTATIONS_DIR = "Annotations"
IMAGES_DIR = "Images"
CAD_DIR = "CAD"
SUFFIX = "_pascal"
VIEWPOINT_FIELDS = ("azimuth", "elevation", "theta", "distance", "focal", "px", "py", "viewport")


def pascal3d_class(folder, category: str | None = None) -> str:
    """The class whose annotations to read: ``<category>_pascal`` if present, else the only
    ``*_pascal`` folder under ``Annotations/``."""
    ann = Path(folder) / ANNOTATIONS_DIR
    found = sorted(p.name[: -len(SUFFIX)] for p in ann.glob(f"*{SUFFIX}") if p.is_dir())
    if category in found:
        return category
    if len(found) == 1:
        return found[0]
    raise ValueError(f"{ann}: {'no' if not found else 'several'} <class>{SUFFIX} folders ({', '.join(found)}); "
                     f"name the category after the Pascal3D+ class or keep one class folder")


def _number(struct, name: str) -> float:
    if name not in getattr(struct, "_fieldnames", ()):
        raise ValueError(f"viewpoint lacks '{name}' (needs {', '.join(VIEWPOINT_FIELDS)})")
    v = np.asarray(getattr(struct, name), np.float64).reshape(-1)
    if v.size != 1 or not np.isfinite(v[0]):
        raise ValueError(f"viewpoint.{name}: expected one finite number, got {v.tolist()}")
    return float(v[0])


def _integer(obj, name: str) -> int:
    """An integer field of an object record (0 when absent or empty)."""
    v = np.asarray(getattr(obj, name, 0)).reshape(-1)
    return int(v[0]) if v.size else 0


def read_pascal3d(folder, category: str | None = None) -> FolderTestSet:
    """Read a Pascal3D+ folder (module docstring); bad objects go to ``errors``."""
    folder = Path(folder)
    cls = pascal3d_class(folder, category)
    out = FolderTestSet(format="pascal3d", root=folder, category=cls, units="CAD units")
    skipped = {"other class": 0, "no continuous viewpoint": 0, "difficult": 0}
    mats = sorted((folder / ANNOTATIONS_DIR / f"{cls}{SUFFIX}").glob("*.mat"))
    if not mats:
        raise ValueError(f"{folder / ANNOTATIONS_DIR / (cls + SUFFIX)}: no .mat annotation files")
    for mat in mats:
        try:
            rec = scipy.io.loadmat(str(mat), squeeze_me=True, struct_as_record=False)["record"]
            objects = np.atleast_1d(rec.objects)
            image = folder / IMAGES_DIR / f"{cls}{SUFFIX}" / str(rec.filename)
            size = np.asarray(getattr(rec, "imgsize", []), np.float64).reshape(-1)
            hw = (int(size[1]), int(size[0])) if size.size >= 2 else None
        except (scipy.io.matlab.MatReadError, KeyError, AttributeError, ValueError, TypeError, OSError) as e:
            out.errors.append(f"{mat}: image (whole file): not a Pascal3D+ record ({type(e).__name__}: {e})")
            continue
        for k, obj in enumerate(objects, start=1):
            name = f"{mat}: object {k}"
            try:
                if str(getattr(obj, "class", "")) != cls:
                    skipped["other class"] += 1
                    continue
                vp = getattr(obj, "viewpoint", None)
                if vp is None or isinstance(vp, np.ndarray) or _number(vp, "distance") == 0:
                    skipped["no continuous viewpoint"] += 1
                    continue
                if _integer(obj, "difficult") == 1:
                    skipped["difficult"] += 1
                    continue
                K, R, T = check_camera(*pascal3d_viewpoint_to_opencv(**{f: _number(vp, f) for f in VIEWPOINT_FIELDS}))
                cad = _integer(obj, "cad_index")
                inst = f"{cls}/{cad:02d}" if cad > 0 else None
                if inst is not None and inst not in out.clouds:
                    off = folder / CAD_DIR / cls / f"{cad:02d}.off"
                    if off.is_file():
                        out.clouds[inst] = out.meshes[inst] = off
                    else:
                        log.warning("%s: CAD model %s missing: its objects are scored for pose only", name, off)
                out.images.append(AnnotatedImage(name=name, image=image, K=K, R=R, T=T, instance=inst,
                                                 box=box_matlab_to_edges(obj.bbox), image_hw=hw))
            except (ValueError, TypeError, AttributeError, IndexError) as e:
                out.errors.append(f"{name}: {e}")
    log.info("%s: %d %s objects; left out: %s", folder, len(out.images), cls,
             ", ".join(f"{n} {why}" for why, n in skipped.items()))
    return out


def nearest_pascal3d_cameras(ts: FolderTestSet) -> FolderTestSet:
    """``ts`` with every camera replaced by its nearest Pascal3D+ viewpoint's (what
    :func:`write_pascal3d` writes and :func:`read_pascal3d` reads back): the camera centre and the
    image position of the world origin kept, the optical axis turned onto the origin."""
    images = []
    for r in ts.images:
        vp = opencv_to_pascal3d_viewpoint(r.K, r.R, r.T)
        vp.pop("axis_offset_deg")
        K, R, T = pascal3d_viewpoint_to_opencv(**vp)
        images.append(dataclasses.replace(r, K=K, R=R, T=T))
    return dataclasses.replace(ts, images=images)


def _mesh_to_off(src: Path, dst: Path) -> None:
    import open3d as o3d  # not at import: vpdr.ingest (the DAG's planning) imports this package

    mesh = o3d.io.read_triangle_mesh(str(src))
    if len(mesh.triangles) == 0:
        raise ValueError(f"{src}: not a triangle mesh (a Pascal3D+ CAD model needs faces)")
    if not o3d.io.write_triangle_mesh(str(dst), mesh, write_ascii=True):
        raise OSError(f"{dst}: could not write the OFF model")


def write_pascal3d(ts: FolderTestSet, out, category: str) -> dict:
    """Write ``ts`` as a Pascal3D+ folder (one ``.mat`` record per image, one object each).

    Pascal3D+ cameras look at the CAD origin with square pixels; each pose is written as its
    nearest viewpoint (:func:`vpdr.geometry.benchmark_cameras.opencv_to_pascal3d_viewpoint`: the
    camera centre and the origin's image position kept, the axis turned onto the origin). An image
    without a box gets the whole image as its box. Every instance needs a mesh (``ts.meshes``).

    Returns:
        dict ``max_axis_offset_deg``: the largest turn (0: every pose written exactly).
    """
    out = Path(out)
    ann, img_dir, cad_dir = (out / ANNOTATIONS_DIR / f"{category}{SUFFIX}", out / IMAGES_DIR / f"{category}{SUFFIX}",
                             out / CAD_DIR / category)
    for d in (ann, img_dir, cad_dir):
        d.mkdir(parents=True, exist_ok=True)
    insts = sorted({r.instance for r in ts.images if r.instance is not None})
    for j, inst in enumerate(insts, start=1):
        if inst not in ts.meshes:
            raise ValueError(f"instance {inst}: no mesh to write as Pascal3D+ CAD model {j:02d}.off")
        _mesh_to_off(ts.meshes[inst], cad_dir / f"{j:02d}.off")
    offsets = []
    for j, r in enumerate(ts.images):
        stem = f"{j:06d}"
        fname = stem + r.image.suffix
        shutil.copyfile(r.image, img_dir / fname)
        hw = r.image_hw
        if hw is None:
            im = cv2.imread(str(r.image), cv2.IMREAD_UNCHANGED)
            if im is None:
                raise ValueError(f"{r.image}: unreadable image")
            hw = im.shape[:2]
        H, W = hw
        box = r.box if r.box is not None else np.array([-0.5, -0.5, W - 0.5, H - 0.5])
        vp = opencv_to_pascal3d_viewpoint(r.K, r.R, r.T)
        offsets.append(vp.pop("axis_offset_deg"))
        obj = np.zeros((1, 1), dtype=[(n, "O") for n in ("class", "bbox", "viewpoint", "cad_index", "truncated",
                                                         "occluded", "difficult")])
        cad = insts.index(r.instance) + 1 if r.instance is not None else 0
        obj[0, 0] = (category, box_edges_to_matlab(box), vp, cad, 0, 0, 0)
        scipy.io.savemat(str(ann / f"{stem}.mat"), {"record": {
            "filename": fname, "imgsize": np.array([W, H, 3], np.float64), "database": "vpdr", "objects": obj}})
    return {"max_axis_offset_deg": float(max(offsets, default=0.0))}
