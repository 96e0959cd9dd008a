"""The project's own test-set format: ``annotations.json`` beside the images.

::

    <folder>/annotations.json    {"images": [per image:
                                     "file": "images/000000.png"      (relative to the folder)
                                     "K": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]   (OpenCV pixel centres)
                                     "R": 3x3, "T": [3]   world-to-camera, p_cam = R p_world + T,
                                                          the category's canonical frame
                                     "box": [x0, y0, x1, y1]   optional: the object's box at pixel
                                                          edges ((-0.5, -0.5) is the top-left corner);
                                                          none: the image is the object's crop
                                     "mask": "masks/000000.png"   optional (> 127 = object)
                                     "instance": "id"     optional: the object shown
                                     "cloud": "x.ply"     optional: its point cloud (default
                                                          instances/<instance>/points.ply)],
                                 "units": "metres"   optional: of T and the clouds (default metres)}
    <folder>/instances/<id>/points.ply, mesh.ply          optional

The synthetic test set (:mod:`vpdr.synth.testset`) is in this format; its other keys (``bbox`` in
the uncropped render, ``K_crop``, ...) are not read.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from vpdr.io import sequence as seqio
from vpdr.testsets.records import AnnotatedImage, FolderTestSet, as_matrix, check_camera

ANNOTATIONS = "annotations.json"
INSTANCES_DIR = "instances"


def read_plain(folder) -> FolderTestSet:
    """Read ``<folder>/annotations.json`` (module docstring); bad records go to ``errors``."""
    folder = Path(folder)
    path = folder / ANNOTATIONS
    try:
        ann = json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: missing (a test set in the plain format needs it)") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from None
    items = ann.get("images") if isinstance(ann, dict) else None
    if not isinstance(items, list):
        raise ValueError(f'{path}: expected {{"images": [...]}}, one entry per image')
    out = FolderTestSet(format="plain", root=folder, category=ann.get("category"),
                        units=str(ann.get("units", "metres")))
    cloud_of: dict[str, Path] = {}
    for i, a in enumerate(items):
        name = f"{path}: image {a.get('file', i) if isinstance(a, dict) else i}"
        try:
            if not isinstance(a, dict):
                raise ValueError("expected an object with file, K, R, T")
            missing = [k for k in ("file", "K", "R", "T") if k not in a]
            if missing:
                raise ValueError(f"missing {', '.join(missing)} (every image needs file, K, R, T)")
            K, R, T = check_camera(a["K"], a["R"], a["T"])
            inst = None if a.get("instance") is None else str(a["instance"])
            if a.get("cloud") is not None:
                if inst is None:
                    inst = f"image:{a['file']}"  # a cloud of its own
                cloud_of[inst] = folder / a["cloud"]
            out.images.append(AnnotatedImage(
                name=name, image=folder / a["file"], K=K, R=R, T=T, instance=inst,
                box=None if a.get("box") is None else as_matrix(a["box"], (4,), "box"),
                mask=None if a.get("mask") is None else folder / a["mask"]))
        except ValueError as e:
            out.errors.append(f"{name}: {e}")
    for inst in sorted({r.instance for r in out.images if r.instance is not None}):
        d = folder / INSTANCES_DIR / inst
        if inst in cloud_of:
            out.clouds[inst] = cloud_of[inst]
        elif (d / seqio.POINTS).is_file():
            out.clouds[inst] = d / seqio.POINTS
        if (d / seqio.MESH).is_file():
            out.meshes[inst] = d / seqio.MESH
    return out


def write_plain(ts: FolderTestSet, out) -> None:
    """Write ``ts`` in the plain format: images and masks copied as ``images/000000<ext>``,
    ``masks/000000.png``, clouds and meshes as ``instances/<id>/points.ply``, ``mesh.ply``."""
    out = Path(out)
    for sub in ("images", "masks"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    # a cloud that is not a PLY point cloud (a CAD mesh) keeps its name and is named per image
    cloud_file = {i: INSTANCES_DIR + "/" + i + "/" + (seqio.POINTS if c.suffix.lower() == ".ply" else c.name)
                  for i, c in ts.clouds.items()}
    records = []
    for j, r in enumerate(ts.images):
        rec = {"file": f"images/{seqio.frame_name(j, r.image.suffix)}", "K": r.K.tolist(), "R": r.R.tolist(),
               "T": r.T.tolist()}
        shutil.copyfile(r.image, out / rec["file"])
        if r.box is not None:
            rec["box"] = [float(x) for x in r.box]
        if r.mask is not None:
            rec["mask"] = f"masks/{seqio.frame_name(j)}"
            shutil.copyfile(r.mask, out / rec["mask"])
        if r.instance is not None:
            rec["instance"] = r.instance
            if r.instance in cloud_file and not cloud_file[r.instance].endswith("/" + seqio.POINTS):
                rec["cloud"] = cloud_file[r.instance]
        records.append(rec)
    for inst in sorted(set(ts.clouds) | set(ts.meshes)):
        d = out / INSTANCES_DIR / inst
        d.mkdir(parents=True, exist_ok=True)
        if inst in ts.clouds:
            shutil.copyfile(ts.clouds[inst], out / cloud_file[inst])
        if inst in ts.meshes:
            shutil.copyfile(ts.meshes[inst], d / seqio.MESH)
    ann = {"category": ts.category, "units": ts.units,
           "pose_convention": "world-to-camera p_cam = R p_world + T, OpenCV axes and pixel centres",
           "images": records}
    (out / ANNOTATIONS).write_text(json.dumps(ann, indent=1) + "\n")
