"""Procedural object instances (cars, chairs) built from convex Open3D primitives.

Canonical category frame (shared by every instance of every category, metres):

- x forward (a car's bonnet, the direction a seated person faces on a chair), y left, z up;
- origin at the *base centre*: the centre of the instance's axis-aligned bounding box in x and y,
  at the height of the lowest point (the floor contact), so the instance stands on ``z = 0``.

An instance is a list of convex parts (boxes, sheared boxes, cylinders) merged into one
``open3d.geometry.TriangleMesh``; each part keeps a label that the colour texture uses
(windows, wheels, lights...). Convexity lets the dense GT point cloud keep only the outer
surface (points inside another part are dropped).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import open3d as o3d
from scipy.spatial import ConvexHull

CATEGORIES = ("car", "chair")

# Unit-box corner order of open3d.geometry.TriangleMesh.create_box: vertex k sits at
# (k & 1, (k >> 2) & 1, (k >> 1) & 1) -- see _hexahedron.
_BOX_CORNERS = np.array(
    [[0, 0, 0], [1, 0, 0], [0, 0, 1], [1, 0, 1], [0, 1, 0], [1, 1, 0], [0, 1, 1], [1, 1, 1]], dtype=np.int64
)


@dataclass
class Part:
    """One convex primitive: vertices (V, 3) float64 metres, triangles (F, 3) int64, a label."""

    label: str
    vertices: np.ndarray
    triangles: np.ndarray

    def halfspaces(self) -> np.ndarray:
        """(P, 4) outward planes ``n . x + d <= 0`` of the part's convex hull."""
        eq = ConvexHull(self.vertices).equations
        return np.unique(np.round(eq, 12), axis=0)  # one plane per facet, not per triangle


@dataclass
class Instance:
    """A category instance in the canonical frame.

    Attributes:
        category: ``car`` or ``chair``.
        params: the continuous shape parameters (metres / degrees) and discrete options.
        parts: convex parts, canonical frame (already centred on the base centre).
        texture_seed: seed of the instance's solid colour texture.
        vertices: (V, 3) float64, triangles: (F, 3) int64 of the merged mesh.
        triangle_part: (F,) int64 index into ``part_labels`` per triangle.
        part_labels: label per part.
    """

    category: str
    params: dict
    parts: list[Part]
    texture_seed: int
    vertices: np.ndarray = field(init=False)
    triangles: np.ndarray = field(init=False)
    triangle_part: np.ndarray = field(init=False)
    part_labels: list[str] = field(init=False)

    def __post_init__(self) -> None:
        verts, tris, tpart, off = [], [], [], 0
        for i, p in enumerate(self.parts):
            verts.append(p.vertices)
            tris.append(p.triangles + off)
            tpart.append(np.full(len(p.triangles), i, dtype=np.int64))
            off += len(p.vertices)
        self.vertices = np.concatenate(verts).astype(np.float64)
        self.triangles = np.concatenate(tris).astype(np.int64)
        self.triangle_part = np.concatenate(tpart)
        self.part_labels = [p.label for p in self.parts]

    @property
    def bbox(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounding box (min (3,), max (3,)) in metres."""
        return self.vertices.min(0), self.vertices.max(0)

    @property
    def size(self) -> float:
        """Object size: bounding-box diagonal in metres."""
        lo, hi = self.bbox
        return float(np.linalg.norm(hi - lo))

    @property
    def centre(self) -> np.ndarray:
        """(3,) bounding-box centre (the camera paths look at it)."""
        lo, hi = self.bbox
        return (lo + hi) / 2.0

    def legacy_mesh(self) -> o3d.geometry.TriangleMesh:
        """The merged mesh as a legacy Open3D mesh (with triangle normals)."""
        m = o3d.geometry.TriangleMesh(
            o3d.utility.Vector3dVector(self.vertices),
            o3d.utility.Vector3iVector(self.triangles.astype(np.int32)),
        )
        m.compute_triangle_normals()
        m.compute_vertex_normals()
        return m

    def tensor_mesh(self) -> o3d.t.geometry.TriangleMesh:
        """The merged mesh as a tensor mesh on CPU:0 (float32 vertices, for ray casting)."""
        dev = o3d.core.Device("CPU:0")
        m = o3d.t.geometry.TriangleMesh(dev)
        m.vertex.positions = o3d.core.Tensor(self.vertices.astype(np.float32), device=dev)
        m.triangle.indices = o3d.core.Tensor(self.triangles.astype(np.int32), device=dev)
        return m


# ---------------------------------------------------------------------------------------------
# primitives (Open3D meshes, returned as numpy arrays)


def _from_o3d(label: str, mesh: o3d.geometry.TriangleMesh) -> Part:
    return Part(
        label,
        np.asarray(mesh.vertices, dtype=np.float64).copy(),
        np.asarray(mesh.triangles, dtype=np.int64).copy(),
    )


def box(label: str, lo, hi) -> Part:
    """Axis-aligned box between corners ``lo`` and ``hi`` (3,)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    m = o3d.geometry.TriangleMesh.create_box(*(hi - lo))
    m.translate(lo)
    return _from_o3d(label, m)


def hexahedron(label: str, corners) -> Part:
    """A box whose 8 corners are moved to ``corners[i, j, k]`` ((2, 2, 2, 3) array; i along x,
    j along y, k along z). Used for sheared / tapered boxes; the caller keeps faces planar."""
    corners = np.asarray(corners, dtype=np.float64)
    if corners.shape != (2, 2, 2, 3):
        raise ValueError(f"corners: expected (2, 2, 2, 3), got {corners.shape}")
    m = o3d.geometry.TriangleMesh.create_box(1.0, 1.0, 1.0)
    unit = np.round(np.asarray(m.vertices)).astype(np.int64)
    m.vertices = o3d.utility.Vector3dVector(corners[unit[:, 0], unit[:, 1], unit[:, 2]])
    return _from_o3d(label, m)


def cylinder(label: str, centre, radius: float, length: float, axis: str = "z", resolution: int = 24) -> Part:
    """Cylinder (a ``resolution``-gon prism) of ``radius`` and ``length`` along ``axis``."""
    m = o3d.geometry.TriangleMesh.create_cylinder(radius, length, resolution=resolution, split=1)
    if axis == "y":
        m.rotate(o3d.geometry.get_rotation_matrix_from_xyz((np.pi / 2, 0.0, 0.0)), center=(0, 0, 0))
    elif axis == "x":
        m.rotate(o3d.geometry.get_rotation_matrix_from_xyz((0.0, np.pi / 2, 0.0)), center=(0, 0, 0))
    m.translate(np.asarray(centre, float))
    return _from_o3d(label, m)


def _prism(x0, x1, y0, y1, z0, z1) -> np.ndarray:
    """(2, 2, 2, 3) corners of an axis-aligned box, for editing into a hexahedron."""
    c = np.empty((2, 2, 2, 3))
    for i, x in enumerate((x0, x1)):
        for j, y in enumerate((y0, y1)):
            for k, z in enumerate((z0, z1)):
                c[i, j, k] = (x, y, z)
    return c


# ---------------------------------------------------------------------------------------------
# categories

CAR_PARAMS = {  # name: (low, high), metres unless noted; sampled uniformly
    "length": (3.6, 5.0),
    "width": (1.6, 2.0),
    "body_height": (0.45, 0.75),  # lower body (bonnet / boot level) above its bottom
    "cabin_length": (0.40, 0.62),  # fraction of the length (at the cabin's base)
    "cabin_offset": (-0.15, 0.05),  # cabin centre along x, fraction of the length (<0: rearwards)
    "cabin_height": (0.35, 0.65),
    "windscreen_slant": (0.12, 0.35),  # fraction of the cabin length lost at the roof, front
    "rear_slant": (0.05, 0.40),  # same at the back (fastback vs. estate)
    "wheel_radius": (0.28, 0.40),
    "wheelbase": (0.56, 0.70),  # fraction of the length
    "nose_drop": (0.0, 0.18),  # how much lower the bonnet's front edge is than its back
}

CHAIR_PARAMS = {
    "seat_width": (0.40, 0.60),
    "seat_depth": (0.38, 0.55),
    "seat_height": (0.38, 0.55),  # top of the seat above the floor
    "seat_thickness": (0.03, 0.08),
    "back_height": (0.30, 0.60),  # above the seat top
    "back_tilt_deg": (0.0, 20.0),  # backwards lean of the back rest
    "back_thickness": (0.02, 0.05),
    "back_gap": (0.0, 0.12),  # open space between seat and back panel (bridged by two posts)
    "leg_thickness": (0.025, 0.06),
    "leg_splay": (0.0, 0.08),  # horizontal outward offset of a foot from its leg's top
    "leg_inset": (0.0, 0.04),  # legs' tops inset from the seat's corners
    "arm_height": (0.18, 0.28),  # arm rests above the seat top (used when has_arms)
}
CHAIR_ARMS_PROB = 0.35


def shape_ranges(category: str, overrides: dict | None = None) -> dict:
    """The category's parameter ranges (CAR_PARAMS / CHAIR_PARAMS) with ``overrides`` ({name: (low,
    high)}, ``synth.shape_ranges``) put in; a name the category does not have is refused by name."""
    if category not in ("car", "chair"):
        raise ValueError(f"category: expected one of {CATEGORIES}, got {category!r}")
    ranges = dict(CAR_PARAMS if category == "car" else CHAIR_PARAMS)
    for k, r in (overrides or {}).items():
        if k not in ranges:
            raise ValueError(f"synth.shape_ranges.{k}: not a {category} parameter (known: {', '.join(ranges)})")
        lo, hi = (float(x) for x in r)
        if not lo <= hi:
            raise ValueError(f"synth.shape_ranges.{k}: expected [low, high] with low <= high, got {list(r)}")
        ranges[k] = (lo, hi)
    return ranges


def sample_params(category: str, rng: np.random.Generator, overrides: dict | None = None) -> dict:
    """Draw one instance's shape parameters (see CAR_PARAMS / CHAIR_PARAMS for ranges and units;
    ``overrides``: :func:`shape_ranges`'). The draws are the same with or without overrides, so an
    instance keeps every parameter that was not overridden."""
    ranges = shape_ranges(category, overrides)
    p = {k: float(rng.uniform(*r)) for k, r in ranges.items()}
    if category == "chair":
        p["has_arms"] = bool(rng.random() < CHAIR_ARMS_PROB)
    return p


def build_car(p: dict) -> list[Part]:
    """Parts of a car from its parameters (x forward, z up; not yet centred)."""
    L, W, r = p["length"], p["width"], p["wheel_radius"]
    z0 = 0.55 * r  # ground clearance: wheels stick out below the body
    z1 = z0 + p["body_height"]
    parts = []
    body = _prism(-L / 2, L / 2, -W / 2, W / 2, z0, z1)
    body[1, :, 1, 2] -= p["nose_drop"]  # sloping bonnet: front top edge lower
    parts.append(hexahedron("body", body))
    cl = p["cabin_length"] * L
    cc = p["cabin_offset"] * L
    c0, c1 = cc - cl / 2, cc + cl / 2
    cw = 0.92 * W / 2
    cab = _prism(c0, c1, -cw, cw, z1 - 0.02, z1 + p["cabin_height"])  # sunk into the body
    cab[1, :, 1, 0] -= p["windscreen_slant"] * cl
    cab[0, :, 1, 0] += p["rear_slant"] * cl
    cab[:, 0, 1, 1] += 0.12 * cw  # tumblehome: the roof is narrower than the waist
    cab[:, 1, 1, 1] -= 0.12 * cw
    parts.append(hexahedron("cabin", cab))
    wb = p["wheelbase"] * L
    tw = 0.22  # tyre width
    for sx in (-1, 1):
        for sy in (-1, 1):
            centre = (sx * wb / 2, sy * (W / 2 - tw / 2 + 0.02), r)
            parts.append(cylinder("wheel", centre, r, tw, axis="y"))
    # lights: thin boxes proud of the front / rear faces (front-back asymmetry, like real cars)
    lz = z1 - 0.12 * p["body_height"]
    zf = z1 - p["nose_drop"] - 0.11  # below the bonnet's lowered front edge
    for sy in (-1, 1):
        y = sy * (W / 2 - 0.28)
        parts.append(
            box("light_front", (L / 2 - 0.05, y - 0.16, zf - 0.07), (L / 2 + 0.012, y + 0.16, zf + 0.05))
        )
        parts.append(box("light_rear", (-L / 2 - 0.012, y - 0.14, lz - 0.10), (-L / 2 + 0.05, y + 0.14, lz)))
    return parts


def build_chair(p: dict) -> list[Part]:
    """Parts of a chair from its parameters (facing +x, z up; not yet centred)."""
    sw, sd, sh, st = p["seat_width"], p["seat_depth"], p["seat_height"], p["seat_thickness"]
    parts = [box("seat", (-sd / 2, -sw / 2, sh - st), (sd / 2, sw / 2, sh))]
    lt, splay, inset = p["leg_thickness"], p["leg_splay"], p["leg_inset"]
    for sx in (-1, 1):
        for sy in (-1, 1):
            # top square under the seat corner, bottom square pushed outwards: a sheared prism
            # whose faces stay planar (parallelepiped) and whose foot is flat on z = 0.
            xt = sx * (sd / 2 - inset - lt / 2)
            yt = sy * (sw / 2 - inset - lt / 2)
            d = splay / np.sqrt(2.0)
            c = np.empty((2, 2, 2, 3))
            for i, dx in enumerate((-lt / 2, lt / 2)):
                for j, dy in enumerate((-lt / 2, lt / 2)):
                    c[i, j, 0] = (xt + dx + sx * d, yt + dy + sy * d, 0.0)
                    c[i, j, 1] = (xt + dx, yt + dy, sh - st / 2)  # top inside the seat
            parts.append(hexahedron("leg", c))
    # back rest: a panel leaning backwards by back_tilt about the seat's rear edge
    tilt = np.deg2rad(p["back_tilt_deg"])
    bt, bh, gap = p["back_thickness"], p["back_height"], p["back_gap"]
    xr = -sd / 2

    def lean(x, z):  # rotate (x, z) about (xr, sh) by the tilt (backwards = towards -x)
        dz = z - sh
        return xr + (x - xr) * np.cos(tilt) - dz * np.sin(tilt), sh + (x - xr) * np.sin(tilt) + dz * np.cos(
            tilt
        )

    def panel(label, y0, y1, za, zb):
        c = np.empty((2, 2, 2, 3))
        for i, x in enumerate((xr, xr + bt)):
            for j, y in enumerate((y0, y1)):
                for k, z in enumerate((za, zb)):
                    xx, zz = lean(x, z)
                    c[i, j, k] = (xx, y, zz)
        return hexahedron(label, c)

    parts.append(panel("back", -sw / 2, sw / 2, sh + gap, sh + bh))
    if gap > 0.01:
        pw = max(lt, 0.03)
        for sy in (-1, 1):
            y0 = sy * sw / 2 - (pw if sy > 0 else 0.0)
            parts.append(panel("back_post", y0, y0 + pw, sh - st / 2, sh + gap + 0.02))
    if p.get("has_arms", False):
        ah, aw = p["arm_height"], 0.05
        for sy in (-1, 1):
            y0 = sy * sw / 2 - (aw if sy > 0 else 0.0)
            parts.append(box("arm", (-sd / 2, y0, sh + ah - 0.035), (sd / 2 + 0.03, y0 + aw, sh + ah)))
            parts.append(
                box(
                    "arm_post",
                    (sd / 2 - 0.06, y0 + 0.01, sh - st / 2),
                    (sd / 2 - 0.02, y0 + aw - 0.01, sh + ah - 0.02),
                )
            )
    return parts


def make_instance(category: str, rng: np.random.Generator, overrides: dict | None = None) -> Instance:
    """Draw a random instance of ``category`` (``overrides``: see :func:`shape_ranges`) and centre it
    on its base centre."""
    params = sample_params(category, rng, overrides)
    parts = build_car(params) if category == "car" else build_chair(params)
    allv = np.concatenate([pt.vertices for pt in parts])
    lo, hi = allv.min(0), allv.max(0)
    shift = np.array([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    for pt in parts:
        pt.vertices = pt.vertices + shift
    return Instance(category, params, parts, texture_seed=int(rng.integers(2**31 - 1)))


def sample_surface_points(inst: Instance, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Area-uniform points on the instance's *outer* surface.

    Points inside another (convex) part and points on faces that rest on the floor are dropped,
    so the cloud is what a perfect reconstruction of the visible shape would give.

    Returns:
        points (n, 3) float64 metres, normals (n, 3) unit outward normals.
    """
    V, F = inst.vertices, inst.triangles
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    cr = np.cross(b - a, c - a)
    area = 0.5 * np.linalg.norm(cr, axis=1)
    nrm = cr / np.maximum(2.0 * area[:, None], 1e-15)
    planes = [pt.halfspaces() for pt in inst.parts]
    pts_out, nrm_out, have = [], [], 0
    while have < n:
        m = int(1.6 * (n - have)) + 64
        tri = rng.choice(len(F), size=m, p=area / area.sum())
        r1, r2 = rng.random(m), rng.random(m)
        s = np.sqrt(r1)
        x = (1 - s)[:, None] * a[tri] + (s * (1 - r2))[:, None] * b[tri] + (s * r2)[:, None] * c[tri]
        keep = ~((x[:, 2] < 1e-4) & (nrm[tri, 2] < -0.5))  # on the floor, facing down
        own = inst.triangle_part[tri]
        for j, (pl, part) in enumerate(zip(planes, inst.parts, strict=True)):
            # only points inside the part's bounding box can be inside the part
            cand = np.flatnonzero(
                keep & (own != j) & np.all((x > part.vertices.min(0)) & (x < part.vertices.max(0)), axis=1)
            )
            if len(cand):
                inside = np.all(x[cand] @ pl[:, :3].T + pl[:, 3] < -1e-5, axis=1)
                keep[cand[inside]] = False
        pts_out.append(x[keep])
        nrm_out.append(nrm[tri[keep]])
        have += int(keep.sum())
    return np.concatenate(pts_out)[:n], np.concatenate(nrm_out)[:n]
