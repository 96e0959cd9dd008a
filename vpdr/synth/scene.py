"""Scenes (instance + textured floor + optional walls + clutter) and the CPU ray-cast renderer.

Rendering uses ``open3d.t.geometry.RaycastingScene`` on ``CPU:0``. Rays are built from the
OpenCV-convention K (pixel centres at integer coordinates) with direction ``R^T K^-1 [u, v, 1]``:
its camera-frame z component is 1, so the ray parameter at the hit *is* the z-depth.
Shading is Lambertian (one sun, optional cast shadows) plus ambient; colours come from solid
textures evaluated at the hit points, so they are view-independent (like a matte real object).
The object may be moved in the room (a turntable, :meth:`Scene.set_object_pose`): its texture is
evaluated at the hit points mapped back into its canonical frame, so it moves with the object,
while the sun stays fixed in the room.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d

from vpdr.geometry.camera import depth_to_points
from vpdr.geometry.transform import camera_centre
from vpdr.synth.config import SynthConfig
from vpdr.synth.shapes import Instance, Part, box, cylinder
from vpdr.synth.texture import FloorTexture, ObjectTexture, PatternTexture

OBJECT_ID = 0  # geometry id of the instance in every scene
_DEV = o3d.core.Device("CPU:0")
_SKY_HORIZON = np.array([0.80, 0.84, 0.88])
_SKY_ZENITH = np.array([0.42, 0.58, 0.85])


@dataclass
class Surface:
    """One geometry of the scene: its kind, texture and per-triangle part index (or None)."""

    kind: str  # "object", "floor", "wall", "clutter"
    texture: object  # callable (points (M, 3), part (M,) or None) -> albedo (M, 3)
    triangle_part: np.ndarray | None = None


def _tensor_mesh(vertices: np.ndarray, triangles: np.ndarray) -> o3d.t.geometry.TriangleMesh:
    m = o3d.t.geometry.TriangleMesh(_DEV)
    m.vertex.positions = o3d.core.Tensor(np.asarray(vertices, np.float32), device=_DEV)
    m.triangle.indices = o3d.core.Tensor(np.asarray(triangles, np.int32), device=_DEV)
    return m


def _quad(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(corners, np.float64), np.array([[0, 1, 2], [0, 2, 3]])


class Scene:
    """A scene to render from many cameras (static, or with the object moved between renders).

    Attributes:
        instance: the object (geometry id ``OBJECT_ID``).
        sun: (3,) unit vector towards the sun (world).
        info: what was placed (for meta.json).
        object_pose: None (the object in its canonical pose) or ``(R (3, 3), t (3,))`` with
            ``p_world = R p + t`` for canonical points ``p``.
    """

    def __init__(self, instance: Instance, sun: np.ndarray, ambient: float, shadows: bool):
        self.instance = instance
        self.sun = np.asarray(sun, np.float64) / np.linalg.norm(sun)
        self.ambient = float(ambient)
        self.shadows = bool(shadows)
        self.rc = o3d.t.geometry.RaycastingScene(device=_DEV)
        self.surfaces: list[Surface] = []
        self.info: dict = {"clutter": [], "walls": 0}
        self.object_pose: tuple[np.ndarray, np.ndarray] | None = None
        self._geometry: list[tuple[np.ndarray, np.ndarray]] = []  # (vertices, triangles), to rebuild rc

    def add(self, kind: str, vertices, triangles, texture, triangle_part=None) -> int:
        gid = int(self.rc.add_triangles(_tensor_mesh(vertices, triangles)))
        if gid != len(self.surfaces):
            raise RuntimeError(f"unexpected geometry id {gid}")
        self.surfaces.append(Surface(kind, texture, triangle_part))
        self._geometry.append((np.asarray(vertices, np.float64), np.asarray(triangles)))
        return gid

    def set_object_pose(self, R: np.ndarray, t: np.ndarray) -> None:
        """Place the object at ``p_world = R p + t`` (canonical ``p``); the rest stays put.

        Open3D's ray-casting scene cannot move a geometry, so it is rebuilt with the same geometry
        ids (under 1 ms per frame with the default room and instance meshes, a few hundred triangles).

        Args:
            R: (3, 3) rotation; t: (3,) translation, metres.
        """
        R, t = np.asarray(R, np.float64), np.asarray(t, np.float64)
        if R.shape != (3, 3) or t.shape != (3,):
            raise ValueError(f"R, t: expected (3, 3), (3,), got {R.shape}, {t.shape}")
        rc = o3d.t.geometry.RaycastingScene(device=_DEV)
        for k, (V, F) in enumerate(self._geometry):
            gid = int(rc.add_triangles(_tensor_mesh(V @ R.T + t if k == OBJECT_ID else V, F)))
            if gid != k:
                raise RuntimeError(f"unexpected geometry id {gid}")
        self.rc = rc
        self.object_pose = (R, t)

    def rays(self, K: np.ndarray, R: np.ndarray, T: np.ndarray, height: int, width: int):
        """Ray origins (3,) and directions (H, W, 3) with unit camera-frame z (OpenCV pixel centres)."""
        d_cam = depth_to_points(np.ones((height, width)), K)  # (u - cx) / fx, (v - cy) / fy, 1
        return camera_centre(R, T), d_cam @ R  # row-vector form of R^T d

    def render(
        self,
        K: np.ndarray,
        R: np.ndarray,
        T: np.ndarray,
        height: int,
        width: int,
        rng: np.random.Generator | None = None,
        rgb_noise_std: float = 0.0,
    ) -> dict:
        """Render one view.

        Args:
            K: (3, 3) OpenCV intrinsics; R: (3, 3), T: (3,) world-to-camera.
            height, width: image size in pixels.
            rng, rgb_noise_std: optional Gaussian image noise (grey levels).

        Returns:
            dict with ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float32 z-depth in metres (0 = sky),
            ``mask`` (H, W) bool object pixels, ``cos_incidence`` (H, W) float32 |cos| of the angle
            between the ray and the surface normal (0 = sky), ``geometry`` (H, W) int32 (-1 = sky).
        """
        K, R, T = (np.asarray(a, np.float64) for a in (K, R, T))
        if K.shape != (3, 3) or R.shape != (3, 3) or T.shape != (3,):
            raise ValueError(f"K, R, T: expected (3, 3), (3, 3), (3,), got {K.shape}, {R.shape}, {T.shape}")
        C, d = self.rays(K, R, T, height, width)
        d = d.reshape(-1, 3)
        rays = np.concatenate([np.broadcast_to(C, d.shape), d], axis=1).astype(np.float32)
        ans = self.rc.cast_rays(o3d.core.Tensor(rays, device=_DEV))
        t = ans["t_hit"].numpy()
        hit = np.isfinite(t)
        gid = np.where(hit, ans["geometry_ids"].numpy().astype(np.int64), -1)
        pid = ans["primitive_ids"].numpy().astype(np.int64)
        n = ans["primitive_normals"].numpy().astype(np.float64)
        idx = np.flatnonzero(hit)
        P = C + t[idx, None].astype(np.float64) * d[idx]
        nh, dh = n[idx], d[idx]
        dn = np.sum(nh * dh, axis=1)
        nh = np.where(dn[:, None] > 0, -nh, nh)  # face the camera (primitives may be seen from inside)
        cos_inc = np.abs(dn) / np.linalg.norm(dh, axis=1)

        albedo = np.empty((len(idx), 3))
        g = gid[idx]
        for k, s in enumerate(self.surfaces):
            m = g == k
            if m.any():
                part = s.triangle_part[pid[idx][m]] if s.triangle_part is not None else None
                Pk = P[m]
                if k == OBJECT_ID and self.object_pose is not None:  # the texture moves with the object
                    Pk = (Pk - self.object_pose[1]) @ self.object_pose[0]  # rows: R^T (p - t)
                albedo[m] = s.texture(Pk, part)

        lam = np.clip(nh @ self.sun, 0.0, None)
        if self.shadows:
            lit = np.flatnonzero(lam > 0)
            if len(lit):
                eps = 1e-3 * max(self.instance.size, 1.0)
                srays = np.concatenate([P[lit] + eps * nh[lit], np.broadcast_to(self.sun, (len(lit), 3))], 1)
                occ = self.rc.test_occlusions(o3d.core.Tensor(srays.astype(np.float32), device=_DEV)).numpy()
                lam[lit[occ]] = 0.0
        shade = self.ambient + (1.0 - self.ambient) * lam

        img = np.empty((height * width, 3))
        sky = ~hit
        up = np.clip(d[sky, 2] / np.linalg.norm(d[sky], axis=1), 0.0, 1.0)[:, None]
        img[sky] = _SKY_HORIZON * (1 - up) + _SKY_ZENITH * up
        img[idx] = albedo * shade[:, None]
        img *= 255.0
        if rng is not None and rgb_noise_std > 0:
            img += rng.normal(0.0, rgb_noise_std, size=img.shape)
        depth = np.zeros(height * width, np.float32)
        depth[idx] = t[idx]
        cos_full = np.zeros(height * width, np.float32)
        cos_full[idx] = cos_inc
        return {
            "rgb": np.clip(np.round(img), 0, 255).astype(np.uint8).reshape(height, width, 3),
            "depth": depth.reshape(height, width),
            "mask": (gid == OBJECT_ID).reshape(height, width),
            "cos_incidence": cos_full.reshape(height, width),
            "geometry": gid.astype(np.int32).reshape(height, width),
        }


def _clutter_part(rng: np.random.Generator, centre_xy, size: float) -> Part:
    """A random box or upright cylinder standing on the floor, largest extent ``size``."""
    x, y = centre_xy
    if rng.random() < 0.6:
        e = size * rng.uniform(0.4, 1.0, size=3)
        e[np.argmax(e)] = size
        p = box("clutter", (-e[0] / 2, -e[1] / 2, 0.0), (e[0] / 2, e[1] / 2, e[2]))
        a = rng.uniform(0, np.pi)
        Rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        p.vertices = p.vertices @ Rz.T + (x, y, 0.0)
        return p
    r = size * rng.uniform(0.2, 0.5)
    h = size * rng.uniform(0.5, 1.0)
    return cylinder("clutter", (x, y, h / 2), r, h, axis="z", resolution=20)


def build_scene(
    inst: Instance, cfg: SynthConfig, rng: np.random.Generator, path_radius: float, eye_height: float
) -> Scene:
    """Place ``inst`` at the origin on a textured floor, with walls and clutter around the path.

    Args:
        path_radius: camera distance from the object (m); walls and clutter scale with it.
        eye_height: highest camera height (m); walls are built taller than it.
    """
    floor_kind = "asphalt" if inst.category == "car" else "planks"
    sun_az, sun_el = rng.uniform(0, 2 * np.pi), np.deg2rad(rng.uniform(35, 70))
    sun = np.array([np.cos(sun_el) * np.cos(sun_az), np.cos(sun_el) * np.sin(sun_az), np.sin(sun_el)])
    scene = Scene(inst, sun, cfg.ambient, cfg.shadows)
    scales = cfg.texture_scales if cfg.object_texture_scales is None else cfg.object_texture_scales
    scene.add("object", inst.vertices, inst.triangles, ObjectTexture(inst, scales), inst.triangle_part)
    s = inst.size
    half = (cfg.backdrop_distance if cfg.backdrop else 3.5) * path_radius
    # The room is turned by a random yaw about the object: an axis-aligned square room told every
    # sequence the camera's azimuth in the object's canonical frame (mod 90 deg), a cue real
    # captures do not have, and a trained network read the viewpoint from the walls (bench run
    # 2026-12-15, benchmarks/bench_background.py: held-out car e_R 45 deg with the object removed
    # from the images, 47 deg with it).
    yaw = rng.uniform(0, 2 * np.pi)
    Rz = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    floor = np.array([[-half, -half, 0], [half, -half, 0], [half, half, 0], [-half, half, 0]]) @ Rz.T
    scene.add("floor", *_quad(floor), FloorTexture(floor_kind, s, cfg.texture_scales, rng))
    if cfg.backdrop:
        h = max(2.5 * eye_height, 1.5 * inst.bbox[1][2])
        c = floor
        for k in range(4):
            a, b = c[k], c[(k + 1) % 4]
            wall = np.array([a, b, b + (0, 0, h), a + (0, 0, h)])
            scene.add("wall", *_quad(wall), PatternTexture(s, cfg.texture_scales, rng, coarser=2.0))
        scene.info["walls"] = 4
    r_out = (0.92 * cfg.backdrop_distance if cfg.backdrop else 2.2) * path_radius
    for _ in range(cfg.n_clutter):
        # beyond the camera path: in view behind the object, never between camera and object
        rho = rng.uniform(1.25 * path_radius, max(r_out, 1.3 * path_radius))
        phi = rng.uniform(0, 2 * np.pi)
        part = _clutter_part(rng, (rho * np.cos(phi), rho * np.sin(phi)), s * rng.uniform(*cfg.clutter_size))
        scene.add(
            "clutter",
            part.vertices,
            part.triangles,
            PatternTexture(s, cfg.texture_scales, rng, sat=(0.3, 0.9), val=(0.3, 0.95)),
        )
        scene.info["clutter"].append(
            {
                "centre": [float(rho * np.cos(phi)), float(rho * np.sin(phi))],
                "extent": (part.vertices.max(0) - part.vertices.min(0)).tolist(),
            }
        )
    scene.info.update({"floor": floor_kind, "floor_half_size": float(half), "room_yaw_deg": float(np.rad2deg(yaw)),
                       "sun": sun.tolist()})
    return scene
