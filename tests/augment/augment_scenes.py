"""A small ray-cast test scene for the augmentation tests (a uniquely named module: test helpers
are imported by module name, so a generic name would clash with other test folders')."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import torch

from vpdr.geometry import camera_centre, depth_to_points, look_at

_DEV = o3d.core.Device("CPU:0")


def _box(lo, hi):
    m = o3d.geometry.TriangleMesh.create_box(*(np.subtract(hi, lo)))
    m.translate(lo)
    return m


class TexturedScene:
    """A floor, two walls, a box and a sphere, with a smooth solid colour texture and Lambertian
    shading (both view-independent, so two renders of the scene must agree where both see it)."""

    def __init__(self):
        meshes = [_box((-6, -6, -0.1), (6, 6, 0.0)),  # floor
                  _box((-6, 5, 0), (6, 5.2, 4)),  # back wall
                  _box((-5.2, -6, 0), (-5, 6, 4)),  # side wall
                  _box((-0.5, -0.4, 0.0), (0.3, 0.4, 0.7)),  # the object: a box ...
                  o3d.geometry.TriangleMesh.create_sphere(0.35, 40).translate((0.6, 0.2, 0.35))]  # ... a ball
        self.rc = o3d.t.geometry.RaycastingScene(device=_DEV)
        for m in meshes:
            self.rc.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(m))
        self.object_ids = (3, 4)
        rng = np.random.default_rng(7)
        # 3 sinusoids per channel, 1.5-4 cycles per metre (>= ~10 pixels per cycle at 3 m, 160 px)
        self.freq = rng.normal(size=(3, 3, 3))
        self.freq *= rng.uniform(1.5, 4.0, size=(3, 3, 1)) / np.linalg.norm(self.freq, axis=-1, keepdims=True)
        self.phase = rng.uniform(0, 2 * np.pi, size=(3, 3))
        self.sun = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])

    def texture(self, P):
        ang = 2 * np.pi * np.einsum("ckd,nd->nck", self.freq, P) + self.phase  # (N, 3 channels, 3 waves)
        return 0.5 + 0.15 * np.sin(ang).sum(-1)

    def render(self, K, R, T, H, W) -> dict:
        """Image (3, H, W) float32 in [0, 1], z-depth (H, W) float32 (0 = nothing), object mask."""
        d = depth_to_points(np.ones((H, W)), K).reshape(-1, 3) @ R  # unit camera-z rays, world frame
        C = camera_centre(R, T)
        rays = np.concatenate([np.broadcast_to(C, d.shape), d], 1).astype(np.float32)
        ans = self.rc.cast_rays(o3d.core.Tensor(rays, device=_DEV))
        t = ans["t_hit"].numpy().astype(np.float64)
        hit = np.isfinite(t)
        P = C + np.where(hit, t, 0)[:, None] * d
        n = ans["primitive_normals"].numpy().astype(np.float64)
        n = np.where((n * d).sum(1, keepdims=True) > 0, -n, n)
        shade = 0.4 + 0.6 * np.clip(n @ self.sun, 0, None)
        img = np.where(hit[:, None], self.texture(P) * shade[:, None], 0.0)
        gid = ans["geometry_ids"].numpy().astype(np.int64)
        mask = hit & np.isin(gid, self.object_ids)
        return {"image": torch.from_numpy(img.reshape(H, W, 3).transpose(2, 0, 1).astype(np.float32)),
                "depth": torch.from_numpy(np.where(hit, t, 0).reshape(H, W).astype(np.float32)),
                "mask": torch.from_numpy(mask.reshape(H, W))}

    def distance(self, X):
        """Unsigned distance (N,) of world points (N, 3) to the scene surface."""
        q = o3d.core.Tensor(np.asarray(X, np.float32), device=_DEV)
        return self.rc.compute_distance(q).numpy()


def orbit_camera(azimuth_deg, elevation_deg=25.0, radius=3.0, target=(0.0, 0.0, 0.35)):
    """World-to-camera (R, T) of a camera on a circle around ``target``, looking at it."""
    a, e = np.deg2rad(azimuth_deg), np.deg2rad(elevation_deg)
    eye = np.asarray(target) + radius * np.array([-np.cos(e) * np.cos(a), -np.cos(e) * np.sin(a), np.sin(e)])
    return look_at(eye, np.asarray(target))
