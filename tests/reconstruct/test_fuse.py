"""GT point-cloud fusion and TSDF integration on a ray-cast scene with exact geometry.

The scene is a box (the object) standing on a floor, seen by cameras circling it; depth is
ray-cast with Open3D (z-depth, Gaussian noise), so every fused point can be scored against the
exact box surface.
"""

from __future__ import annotations

import numpy as np
import open3d as o3d
import open3d.core as o3c
import pytest

from vpdr.geometry import intrinsics_matrix, look_at, opencv_to_colmap_intrinsics
from vpdr.reconstruct.fuse import (
    FuseConfig,
    TSDFConfig,
    camera_frame_of_path,
    fuse_pointcloud,
    integrate_tsdf,
    read_ply,
    voxel_mean,
    write_ply,
)

BOX = (0.4, 0.3, 0.5)  # object extent (metres), standing on z = 0, centred on the z axis


def box_scene(n=24, H=180, W=240, radius=1.5, elev_deg=30.0, arc_deg=360.0, noise=0.002, scale=1.0, seed=0):
    """Depth maps (N, H, W) of the box on a floor; K (3, 3); R (N, 3, 3), T (N, 3); the box mesh."""
    box = o3d.geometry.TriangleMesh.create_box(*BOX)
    box.translate((-BOX[0] / 2, -BOX[1] / 2, 0.0))
    floor = o3d.geometry.TriangleMesh.create_box(6.0, 6.0, 0.01)
    floor.translate((-3.0, -3.0, -0.01))
    scene = o3d.t.geometry.RaycastingScene()
    for m in (box, floor):
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(m))
    f = W / 2 / np.tan(np.radians(30))
    K = intrinsics_matrix(f, f, (W - 1) / 2, (H - 1) / 2)
    az = np.radians(np.linspace(0, arc_deg, n, endpoint=arc_deg < 360))
    e = np.radians(elev_deg)
    target = np.array([0.0, 0.0, BOX[2] / 2])
    ring = np.stack([np.cos(e) * np.cos(az), np.cos(e) * np.sin(az), np.full(n, np.sin(e))], 1)
    eye = target + radius * ring
    R, T = look_at(eye, target, up=(0.0, 0.0, 1.0))
    rng = np.random.default_rng(seed)
    D = np.zeros((n, H, W), np.float32)
    for i in range(n):
        ext = np.eye(4)
        ext[:3, :3], ext[:3, 3] = R[i], T[i]
        # create_rays_pinhole puts pixel centres at +0.5.
        rays = scene.create_rays_pinhole(o3c.Tensor(opencv_to_colmap_intrinsics(K)), o3c.Tensor(ext), W, H)
        t = scene.cast_rays(rays)["t_hit"].numpy()
        z = t * (rays.numpy()[..., 3:] @ R[i][2])  # distance along the ray -> z-depth
        z[~np.isfinite(z)] = 0.0
        D[i] = np.where(z > 0, z + rng.normal(0.0, noise, z.shape), 0.0)
    if scale != 1.0:  # the same scene in "SfM units"
        D, T = D * scale, T * scale
        box.scale(scale, center=(0.0, 0.0, 0.0))
    return D, K, R, T, box


def distance_to(mesh, pts):
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    return scene.compute_distance(o3c.Tensor(np.asarray(pts, np.float32))).numpy()


SIZE = float(np.linalg.norm(BOX))


@pytest.fixture(scope="module")
def scene():
    return box_scene()


@pytest.fixture(scope="module")
def fused(scene):
    D, K, R, T, _ = scene
    return fuse_pointcloud(D, np.ones_like(D), K, R, T)


def test_fuse_isolates_the_object(scene, fused):
    box = scene[-1]
    pts, info = fused
    assert pts.shape == (30000, 3) and pts.dtype == np.float64 and not info["with_replacement"]
    d = distance_to(box, pts)
    assert np.median(d) < 0.005 * SIZE, np.median(d)  # measured 0.5 mm with 2 mm depth noise
    assert np.percentile(d, 99) < 0.03 * SIZE  # no floor, no background, no outliers left
    assert np.mean(pts[:, 2] < 0.005) < 0.001  # floor removed
    assert info["up"] @ [0, 0, 1] > np.cos(np.radians(0.5))  # up from the ground plane
    assert info["plane"] is not None and abs(info["plane"][3]) < 0.005  # the floor is z = 0
    assert np.isclose(info["path_radius"], 1.5 * np.cos(np.radians(30)), rtol=1e-3)
    # Every face the cameras see is covered: points on the top and on all four sides.
    top = np.abs(pts[:, 2] - BOX[2]) < 0.01
    sides = [np.abs(pts[:, 0] - s * BOX[0] / 2) < 0.01 for s in (-1, 1)]
    sides += [np.abs(pts[:, 1] - s * BOX[1] / 2) < 0.01 for s in (-1, 1)]
    assert top.sum() > 1000 and all(s.sum() > 1000 for s in sides)


def test_fuse_is_scale_free(scene, fused):
    """SfM units: the same scene 20x smaller gives the same cloud, 20x smaller."""
    D, K, R, T, box = scene
    pts = fused[0]
    Ds, _, _, Ts, _ = box_scene(scale=0.05)
    pts_s, info_s = fuse_pointcloud(Ds, None, K, R, Ts)
    assert np.isclose(info_s["path_radius"], 0.05 * 1.5 * np.cos(np.radians(30)), rtol=1e-3)
    assert abs(np.median(distance_to(box, pts_s / 0.05)) - np.median(distance_to(box, pts))) < 0.002 * SIZE
    q = [1, 50, 99]
    assert np.allclose(np.percentile(pts_s, q, axis=0) / 0.05, np.percentile(pts, q, axis=0), atol=0.01)


def test_fuse_partial_arc_and_unknown_up():
    """A 270 deg arc in a rotated world frame (as a reconstruction's first-camera frame is)."""
    D, K, R, T, box = box_scene(n=18, arc_deg=270.0, seed=1)
    Rw, _ = look_at(np.array([0.2, 1.0, 0.4]), np.zeros(3))  # some world rotation
    tw = np.array([0.3, -0.1, 2.0])
    R2 = R @ Rw.T
    T2 = T - (R2 @ tw[:, None])[..., 0]  # X' = Rw X + tw
    path = camera_frame_of_path(R2, T2)
    # The circle fit finds the circle's centre, not the centroid (0.3 r off for a 270 deg arc).
    centre_true = Rw @ np.array([0.0, 0.0, BOX[2] / 2 + 1.5 * np.sin(np.radians(30))]) + tw
    assert np.linalg.norm(path["centre"] - centre_true) < 1e-6
    pts, info = fuse_pointcloud(D, None, K, R2, T2)
    assert info["up"] @ (Rw @ [0, 0, 1]) > np.cos(np.radians(0.5))
    d = distance_to(box, (pts - tw) @ Rw)
    assert np.median(d) < 0.005 * SIZE and np.percentile(d, 99) < 0.03 * SIZE


def test_fuse_fps_sampling_and_no_smoothing(scene):
    D, K, R, T, box = scene
    pts, info = fuse_pointcloud(D, None, K, R, T, FuseConfig(n_points=5000, sampling="fps",
                                                              laplacian_iterations=0))
    assert pts.shape == (5000, 3)
    assert np.median(distance_to(box, pts)) < 0.005 * SIZE


def test_laplacian_reduces_noise(scene, fused):
    D, K, R, T, box = scene
    raw, _ = fuse_pointcloud(D, None, K, R, T, FuseConfig(laplacian_iterations=0))
    smooth = fused[0]
    assert np.median(distance_to(box, smooth)) < 0.8 * np.median(distance_to(box, raw))


def test_confidence_and_bad_inputs(scene):
    D, K, R, T, _ = scene
    with pytest.raises(ValueError, match="no valid depth"):
        fuse_pointcloud(D, np.zeros_like(D), K, R, T)
    with pytest.raises(ValueError, match=r"R: expected \(24, 3, 3\)"):
        fuse_pointcloud(D, None, K, R[:3], T)
    with pytest.raises(ValueError, match=r"D_conf: expected"):
        fuse_pointcloud(D, D[:2], K, R, T)
    with pytest.raises(ValueError, match="sampling"):
        fuse_pointcloud(D, None, K, R, T, FuseConfig(sampling="poisson"))


def test_write_ply_roundtrip(tmp_path):
    pts = np.random.default_rng(0).normal(size=(1000, 3))
    write_ply(tmp_path / "points.ply", pts)
    assert np.allclose(read_ply(tmp_path / "points.ply"), pts)
    assert [p.name for p in tmp_path.iterdir()] == ["points.ply"]  # no temporary left behind
    with pytest.raises(ValueError):
        write_ply(tmp_path / "bad.ply", pts[:, :2])


def test_voxel_mean():
    pts = np.array([[0.01, 0.01, 0.01], [0.03, 0.03, 0.03], [1.05, 0.0, 0.0]])
    out = voxel_mean(pts, 0.1)
    assert np.allclose(sorted(map(tuple, out)), [(0.02, 0.02, 0.02), (1.05, 0.0, 0.0)])


def test_integrate_tsdf_surface(scene):
    """TSDF (VoxelBlockGrid) with Open3D's +0.5 pixel centres: surface within a fraction of a voxel."""
    D, K, R, T, box = scene
    out = integrate_tsdf(D, K, R, T, cfg=TSDFConfig(voxel_size=0.008, depth_max=2.5))
    pts = out["points"]
    above = pts[pts[:, 2] > 0.02]  # the floor is in the grid too
    d = distance_to(box, above[np.abs(above).max(1) < 0.5])
    assert len(d) > 1000 and np.median(d) < 0.002, np.median(d)  # voxel 8 mm, noise 2 mm
    assert len(out["triangles"]) > 1000
