"""Annotated test images as the three readers return them, and the checks every record passes.

A record is one object in one image: the image file, its camera ``K`` (OpenCV pixel centres) and
ground-truth pose ``(R, T)`` (world-to-camera, the category's canonical frame), an optional object
box and mask, and the instance whose point cloud it shows. Readers never raise for one bad record:
they keep its reason in :attr:`FolderTestSet.errors`, named ``<annotation file>: image <id>``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROTATION_TOL = 1e-4
"""Largest ``|R R^T - I|`` accepted as a rotation (annotations written with 5-6 digits pass)."""


@dataclass
class AnnotatedImage:
    """One test object.

    Attributes:
        name: how messages name it, ``<annotation file>: image <id>``.
        image: the image file.
        K: (3, 3) intrinsics, OpenCV pixel centres; R: (3, 3), T: (3,) world-to-camera, the
            category's canonical frame (units of the test set's clouds).
        instance: the object instance (key of :attr:`FolderTestSet.clouds`), or None.
        box: (4,) object box ``x0, y0, x1, y1`` at pixel edges (:mod:`vpdr.data.crops`), or None:
            the image is the object's crop already.
        mask: object mask image (non-zero above 127 = object), or None.
        box_from_mask: no box was annotated; the mask's box is the object box (CO3D).
        image_hw: the image size the annotation states (checked against the file), or None.
    """

    name: str
    image: Path
    K: np.ndarray
    R: np.ndarray
    T: np.ndarray
    instance: str | None = None
    box: np.ndarray | None = None
    mask: Path | None = None
    box_from_mask: bool = False
    image_hw: tuple[int, int] | None = None


@dataclass
class FolderTestSet:
    """A test set folder read into records (images are not loaded yet).

    Attributes:
        format: ``plain``, ``pascal3d`` or ``co3d``.
        root: the folder.
        images: the records that could be read, in the format's order (the first part fits T_G).
        clouds: instance -> point-cloud file (PLY) or mesh (OFF / PLY mesh; sampled when loaded).
        meshes: instance -> mesh file, where the format has one (Pascal3D+'s CAD models).
        errors: one line per record that could not be read: ``<annotation file>: image <id>: why``.
        category: the category (Pascal3D+ class), where the format names one.
        units: the unit of the poses' translations and the clouds: ``metres`` (plain, unless its
            ``units`` key says otherwise), ``CAD units`` (Pascal3D+), ``SfM units`` (CO3D).
    """

    format: str
    root: Path
    images: list[AnnotatedImage] = field(default_factory=list)
    clouds: dict[str, Path] = field(default_factory=dict)
    meshes: dict[str, Path] = field(default_factory=dict)
    errors: list[str] = field(default_factory=list)
    category: str | None = None
    units: str = "metres"


def as_matrix(value, shape: tuple[int, ...], what: str) -> np.ndarray:
    """``value`` as a finite float64 array of ``shape``; ValueError naming ``what`` otherwise."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{what}: expected numbers of shape {shape}, got {value!r:.60}") from None
    if a.shape != shape:
        raise ValueError(f"{what}: expected shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what}: contains inf or nan")
    return a


def check_camera(K, R, T) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """K (3, 3) pinhole with positive focals and last row 0 0 1; R (3, 3) a rotation (within
    :data:`ROTATION_TOL`, det +1); T (3,). Returns them as float64; ValueError says what is wrong."""
    K, R, T = as_matrix(K, (3, 3), "K"), as_matrix(R, (3, 3), "R"), as_matrix(T, (3,), "T")
    if np.abs(K[2] - [0.0, 0.0, 1.0]).max() > 1e-9 or np.abs(K[1, 0]) > 1e-9 or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError(f"K: expected [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0, got {K.tolist()}")
    err = float(np.abs(R @ R.T - np.eye(3)).max())
    det = float(np.linalg.det(R))
    if err > ROTATION_TOL or det < 0:
        raise ValueError(f"R is not a rotation (R R^T - I up to {err:.2g}, det {det:.3f}); a world-to-camera "
                         "rotation matrix is expected (transposed, or a camera-to-world pose with its translation?)")
    return K, R, T


def check_box(box, image_hw: tuple[int, int], slack: float = 1.0) -> np.ndarray:
    """A box (4,) at pixel edges that is non-empty and inside an (H, W) image, up to ``slack``
    pixels beyond its edges (rounding of the annotations); ValueError otherwise."""
    b = as_matrix(box, (4,), "box")
    H, W = image_hw
    if not (b[2] > b[0] and b[3] > b[1]):
        raise ValueError(f"box {b.tolist()}: empty (x1 <= x0 or y1 <= y0)")
    lo, hi = -0.5 - slack, np.array([W - 0.5, H - 0.5]) + slack
    if b[0] < lo or b[1] < lo or b[2] > hi[0] or b[3] > hi[1]:
        raise ValueError(f"box {b.tolist()}: outside the {W}x{H} image (pixel edges run from -0.5 to "
                         f"{W - 0.5}, {H - 0.5})")
    return b


MESH_SUFFIXES = (".off", ".obj", ".stl")


def read_cloud(path, n_points: int = 10000, seed: int = 0) -> np.ndarray:
    """(P, 3) float64 points of a point-cloud file (PLY, PCD, XYZ), or ``n_points`` seeded uniform
    samples of a mesh's surface (OFF, OBJ, STL: Pascal3D+'s CAD models). ValueError if empty."""
    import open3d as o3d

    path = Path(path)
    if path.suffix.lower() in MESH_SUFFIXES:
        mesh = o3d.io.read_triangle_mesh(str(path))
        if len(mesh.triangles) == 0:
            raise ValueError(f"{path}: missing, unreadable or empty mesh")
        o3d.utility.random.seed(seed)
        pts = np.asarray(mesh.sample_points_uniformly(n_points).points, np.float64)
    else:
        pts = np.asarray(o3d.io.read_point_cloud(str(path)).points, np.float64)
    if len(pts) == 0:
        raise ValueError(f"{path}: missing, unreadable or empty point cloud")
    return pts
