"""Test scenes for the augmentation: a small ray-cast scene and a tiny synthetic car sequence."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest
import torch

from vpdr.geometry import camera_centre, depth_to_points, intrinsics_matrix, look_at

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


@pytest.fixture(autouse=True)
def one_torch_thread():
    """Run these tests on one torch thread: on the shared 2-core machine, OpenMP threads that spin
    while other jobs hold the cores made the warp 30x slower (0.2 s -> 6 s for 6 x 120 x 160)."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="session")
def scene() -> TexturedScene:
    return TexturedScene()


def orbit_camera(azimuth_deg, elevation_deg=25.0, radius=3.0, target=(0.0, 0.0, 0.35)):
    """World-to-camera (R, T) of a camera on a circle around ``target``, looking at it."""
    a, e = np.deg2rad(azimuth_deg), np.deg2rad(elevation_deg)
    eye = np.asarray(target) + radius * np.array([-np.cos(e) * np.cos(a), -np.cos(e) * np.sin(a), np.sin(e)])
    return look_at(eye, np.asarray(target))


@pytest.fixture(scope="session")
def small_K():
    """120x160 pixels, 60 degrees horizontal field of view."""
    f = 80.0 / np.tan(np.deg2rad(30.0))
    return intrinsics_matrix(f, f, 79.5, 59.5), 120, 160


@pytest.fixture(scope="session")
def car_sequence(tmp_path_factory):
    """Factory: a 3-frame synthetic car walk-around (~5 degrees between frames) written by
    vpdr.synth and read back through vpdr.io.sequence: dict of image (N, 3, H, W) float in [0, 1],
    depth (N, H, W) clean GT z-depth, mask (N, H, W) object pixels, K, R, T (N, ...) float64."""
    from vpdr.io import sequence as seqio
    from vpdr.synth import SynthConfig, generate_sequence

    cache = {}

    def make(texture_scales=(2.0, 5.0, 12.0), size=(240, 320)):
        key = (tuple(texture_scales), tuple(size))
        if key in cache:
            return cache[key]
        root = tmp_path_factory.mktemp("car")
        cfg = SynthConfig(height=size[0], width=size[1], n_frames=(3, 3), arc_deg=(10.0, 10.0),
                          rgb_noise_std=0.0, gt_points=100, n_clutter=2, texture_scales=tuple(texture_scales))
        generate_sequence("car", 0, root / "seq", root / "gt", cfg, seed=0)
        cams = seqio.read_cameras(root / "gt" / seqio.CAMERAS)
        frames = seqio.read_gt_frames(root / "gt" / seqio.FRAMES)
        rgb = np.stack([seqio.read_rgb(p) for p in seqio.list_frames(root / "seq" / seqio.RGB_DIR)])
        out = {"image": torch.from_numpy(rgb).permute(0, 3, 1, 2).float() / 255.0,
               "depth": torch.from_numpy(frames["depth"]), "mask": torch.from_numpy(frames["mask"]),
               **{k: torch.from_numpy(cams[k]) for k in ("K", "R", "T")}}
        cache[key] = out
        return out

    return make
