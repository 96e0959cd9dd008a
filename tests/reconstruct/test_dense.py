"""CPU multi-view dense depth (vpdr.reconstruct.dense) against ground-truth depth: an analytic
textured sphere with exact cameras, and the synthetic car with COLMAP's cameras."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest

from vpdr.frames import FramesConfig, extract_frames
from vpdr.geometry import align_poses_sim3, intrinsics_matrix, look_at, relative_pose
from vpdr.io import sequence as seqio
from vpdr.reconstruct.dense import (
    DenseConfig,
    _visible_points,
    dense_depth,
    fuse_depths,
    pair_depth,
    patch_match_available,
    patch_match_depth,
    read_colmap_array,
    select_neighbours,
)
from vpdr.reconstruct.sfm import SfMConfig, run_sfm

# ------------------------------------------------------------------------------------------------
# an analytic scene: a unit sphere with a solid colour texture on a textured floor, grey sky


def _solid_texture(X, seed, n=24):
    rng = np.random.default_rng(seed)
    dirs = rng.normal(size=(n, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    freq = rng.uniform(4, 40, size=n)
    phase = rng.uniform(0, 2 * np.pi, size=(n, 3))
    s = (X @ (dirs * freq[:, None]).T)[..., None] + phase  # (..., n, 3)
    return np.clip(0.5 + 0.5 * np.tanh(np.sin(s).sum(-2) / np.sqrt(n) * 1.5), 0, 1)


def render_sphere_scene(K, R, T, H, W):
    """Ray-cast one view. Returns rgb (H, W, 3) uint8, z-depth (H, W) (0 = sky), sphere mask."""
    v, u = np.meshgrid(np.arange(H, dtype=float), np.arange(W, dtype=float), indexing="ij")
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    d = rays @ R  # world directions with camera z = 1, so the ray parameter is the z-depth
    o = -R.T @ T
    b, a, c = d @ o, (d * d).sum(-1), o @ o - 1.0
    disc = b * b - a * c
    t_s = np.where(disc > 0, (-b - np.sqrt(np.maximum(disc, 0))) / a, np.inf)
    t_s = np.where(t_s > 0, t_s, np.inf)
    dz = np.where(d[..., 2] < -1e-9, d[..., 2], -1.0)
    t_g = np.where(d[..., 2] < -1e-9, (-1.0 - o[2]) / dz, np.inf)
    t_g = np.where(np.linalg.norm(o + np.where(np.isfinite(t_g), t_g, 0)[..., None] * d, axis=-1) < 6, t_g,
                   np.inf)
    t = np.minimum(t_s, t_g)
    P = o + np.where(np.isfinite(t), t, 0)[..., None] * d
    sphere = np.isfinite(t_s) & (t_s <= t_g)
    floor = np.isfinite(t_g) & (t_g < t_s)
    col = np.full(P.shape, 0.6)
    col[sphere] = _solid_texture(P[sphere], 1)
    col[floor] = 0.3 + 0.4 * _solid_texture(P[floor] * 0.5, 2)
    return (col * 255).round().astype(np.uint8), np.where(np.isfinite(t), t, 0.0), sphere


def ring_cameras(n, step_deg, H, W, radius=3.5, height=1.2):
    f = 300.0 * W / 320
    K = intrinsics_matrix(f, f, W / 2 - 0.5 + 3.0, H / 2 - 0.5 - 2.0)
    ang = np.radians(step_deg) * np.arange(n)
    eye = np.stack([radius * np.cos(ang), radius * np.sin(ang), np.full(n, height)], -1)
    R, T = look_at(eye, np.tile([0.0, 0.0, -0.2], (n, 1)))
    return K, R, T


def sparse_points(rng):
    p = rng.normal(size=(2000, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    floor = np.c_[rng.uniform(-4, 4, (1000, 2)), np.full(1000, -1.0)]
    return np.r_[p, floor]


@pytest.fixture(scope="module")
def sphere_ring():
    H, W = 180, 240
    K, R, T = ring_cameras(12, 15.0, H, W)  # a 165 deg arc
    views = [render_sphere_scene(K, R[i], T[i], H, W) for i in range(len(R))]
    images, depth, mask = (np.stack(x) for x in zip(*views, strict=True))
    return images, depth, mask, K, R, T, sparse_points(np.random.default_rng(0))


def abs_rel(D, gt, m):
    return float(np.median(np.abs(D[m] - gt[m]) / gt[m]))


# ------------------------------------------------------------------------------------------------


def test_sphere_ring_with_exact_cameras(sphere_ring):
    """Measured: 94% of sphere pixels valid, 0.16% median abs-rel error; the grey sky is invalid."""
    images, gt, mask, K, R, T, P = sphere_ring
    D, conf = dense_depth(images, K, R, T, P, DenseConfig(threads=2))
    assert D.shape == gt.shape and D.dtype == np.float32 and conf.dtype == np.float32
    valid = D > 0
    assert valid[mask].mean() >= 0.9
    assert abs_rel(D, gt, mask & valid) < 0.01
    assert abs_rel(D, gt, (gt > 0) & valid) < 0.01  # the floor too
    assert valid[gt == 0].mean() < 0.1  # textureless sky: the validity mask drops it
    assert conf.min() >= 0 and conf.max() <= 1
    np.testing.assert_array_equal(conf > 0, valid)


def test_vertical_and_reversed_baselines():
    """Pairs whose epipolar lines are vertical, or whose second camera is on the left, go through
    the transposed / mirrored SGBM paths and must give the same accuracy."""
    H, W = 180, 240
    K = intrinsics_matrix(225.0, 225.0, 121.0, 88.0)
    eyes = np.array([[3.5, 0.0, 0.2], [3.5, 0.0, 0.7], [3.5, 0.5, 0.2], [3.5, -0.5, 0.2]])
    R, T = look_at(eyes, np.zeros((4, 3)))
    views = [render_sphere_scene(K, R[i], T[i], H, W) for i in range(4)]
    grey = [v[0].mean(-1).astype(np.uint8) for v in views]
    gt, mask = views[0][1], views[0][2]
    X = _visible_points(K, R[0], T[0], sparse_points(np.random.default_rng(1)), H, W)
    for j in (1, 2, 3):  # up, right, left
        R_rel, T_rel = relative_pose(R[0], T[0], R[j], T[j])
        d = pair_depth(grey[0], grey[j], K, R_rel, T_rel, X, DenseConfig())
        ok = np.isfinite(d) & mask
        assert ok.sum() / mask.sum() > 0.8, j
        assert abs_rel(d, gt, ok) < 0.01, j
    # forward motion (epipole inside the image) is refused rather than rectified badly
    R_f, T_f = look_at(np.array([2.5, 0.0, 0.2]), np.zeros(3))
    R_rel, T_rel = relative_pose(R[0], T[0], R_f, T_f)
    assert pair_depth(grey[0], grey[0], K, R_rel, T_rel, X, DenseConfig()) is None


def test_neighbours_by_viewpoint_not_index():
    """A ring of 72 frames 5 deg apart, stored shuffled: the neighbours are the frames 10 deg away
    (the target angle), then 5 or 15 deg; across the end of the circle too."""
    n = 72
    ang = np.radians(5.0 * np.arange(n))
    C = np.stack([3 * np.cos(ang), 3 * np.sin(ang), np.zeros(n)], -1)
    perm = np.random.default_rng(0).permutation(n)
    inv = np.argsort(perm)
    Cs = C[perm]  # stored order: frame k is ring position perm[k]
    reg = np.ones(n, bool)
    cfg = DenseConfig(n_neighbours=4, target_angle_deg=10.0)
    got = select_neighbours(int(inv[0]), reg, Cs, np.zeros(3), cfg)
    assert set(perm[got[:2]].tolist()) == {2, 70}  # exactly 10 deg first, across the loop too
    assert set(perm[got[2:]].tolist()) <= {1, 3, 69, 71}  # then 5 or 15 deg (equally far from 10)
    reg[inv[2]] = False
    got = select_neighbours(int(inv[0]), reg, Cs, np.zeros(3), cfg)
    assert 2 not in perm[got].tolist() and 70 in perm[got].tolist()
    # only angles within [min, max]: ring steps 10, 11, 12 on both sides qualify, 10 first
    wide = DenseConfig(min_angle_deg=48, max_angle_deg=62)
    got = select_neighbours(int(inv[0]), reg, Cs, np.zeros(3), wide)
    steps = [min(perm[j], n - perm[j]) for j in got]
    assert len(got) == 4 and steps[:2] == [10, 10] and steps[2:] == [11, 11]


def test_fuse_depths_agreement_and_confidence():
    nan = np.nan
    est = np.array([
        [1.0, 1.0, nan, 5.0],
        [1.01, 1.5, nan, 5.05],
        [0.99, nan, nan, nan],
        [2.0, nan, 3.0, nan],
    ], np.float32)[:, None, :]  # 4 neighbours, 1 x 4 pixels
    D, conf = fuse_depths(est, DenseConfig(consistency=0.02, min_consistent=2))
    np.testing.assert_allclose(D[0], [1.0, 0.0, 3.0, 5.025], rtol=1e-6)
    # 3 of 4 agree | two that disagree: invalid | a lone estimate | 2 of 2 agree
    np.testing.assert_allclose(conf[0], [0.75, 0.0, 0.25, 0.5])


def test_unregistered_frames_and_bad_shapes(sphere_ring):
    images, gt, mask, K, R, T, P = sphere_ring
    reg = np.zeros(6, bool)
    reg[[0, 1, 2, 4]] = True
    Rn, Tn = R[:6].copy(), T[:6].copy()
    Rn[5] = np.nan  # not registered: NaN pose
    D, conf = dense_depth(images[:6], K, Rn, Tn, P, DenseConfig(), reg)
    assert (D[3] == 0).all() and (D[5] == 0).all() and (conf[[3, 5]] == 0).all()
    assert (D[1][mask[1]] > 0).mean() > 0.8
    D1, _ = dense_depth(images[:2], K, R[:2], T[:2], P, DenseConfig(), np.array([True, False]))
    assert (D1 == 0).all()  # one registered frame: nothing to match against
    with pytest.raises(ValueError, match="images"):
        dense_depth(images[..., 0], K, R, T, P)
    with pytest.raises(ValueError, match="R, T"):
        dense_depth(images[:3], K, R, T, P)
    with pytest.raises(ValueError, match="K"):
        dense_depth(images, K[:2], R, T, P)


def test_threads_do_not_change_the_result(sphere_ring):
    images, _, _, K, R, T, P = sphere_ring
    a = dense_depth(images[:5], K, R[:5], T[:5], P, DenseConfig(threads=1))
    b = dense_depth(images[:5], K, R[:5], T[:5], P, DenseConfig(threads=2))
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def test_patch_match_needs_cuda():
    pycolmap = pytest.importorskip("pycolmap")
    assert patch_match_available() == bool(pycolmap.has_cuda)


def test_read_colmap_array(tmp_path):
    """COLMAP's dense array format: "W&H&C&" then float32, x fastest (its write_array)."""
    a = np.arange(12, dtype=np.float32).reshape(3, 4) / 7
    (tmp_path / "d.bin").write_bytes(b"4&3&1&" + a.tobytes())
    np.testing.assert_array_equal(read_colmap_array(tmp_path / "d.bin"), a)
    b = np.arange(24, dtype=np.float32).reshape(3, 4, 2)
    (tmp_path / "n.bin").write_bytes(b"4&3&2&" + np.ascontiguousarray(b.transpose(2, 0, 1)).tobytes())
    np.testing.assert_array_equal(read_colmap_array(tmp_path / "n.bin"), b)
    (tmp_path / "bad.bin").write_bytes(b"4&3&1&" + a.tobytes()[:-4])
    with pytest.raises(ValueError, match="header says 4x3x1"):
        read_colmap_array(tmp_path / "bad.bin")


# ------------------------------------------------------------------------------------------------
# synthetic car: COLMAP cameras + SGBM depth vs ground truth


def synth_car_sfm(tmp_path_factory):
    """Same as test_sfm.synth_car_sfm (shared cache file: the car reconstructs once per session)."""
    synth = pytest.importorskip("vpdr.synth", reason="vpdr.synth (the generator) is not available")
    root = tmp_path_factory.getbasetemp() / "synth_car_rgb"
    cache = root / "sfm.pkl"
    if not cache.exists():
        seq, gt = root / "seq", root / "gt"
        synth.generate_sequence("car", 0, seq, gt, synth.SynthConfig(), seed=0)
        intr = seqio.read_intrinsics(seq / seqio.INTRINSICS)
        frames = root / "frames"
        df = extract_frames(seq / seqio.VIDEO, frames / "images", intr, FramesConfig(max_frames=None),
                            index_path=frames / "frames.parquet")
        sf = df[df.selected].source_frame.to_numpy()
        res = run_sfm(root / "frames" / "images", root / "sfm", np.array(df.attrs["K"]), SfMConfig(threads=2),
                      source_frames=sf)
        cache.write_bytes(pickle.dumps({"res": res, "source_frames": sf}))
    d = pickle.loads(cache.read_bytes())
    cams = seqio.read_cameras(root / "gt" / seqio.CAMERAS)
    meta = json.loads((root / "gt" / seqio.META).read_text())
    return d["res"], d["source_frames"], cams, meta, root


@pytest.mark.slow
def test_synthetic_car_dense_depth(tmp_path_factory):
    """Issue 3 target: valid on >= 90% of object pixels, median abs-rel error < 2% after removing
    the SfM scale with the Sim(3) fit. Measured: 92-95% valid, 0.35%."""
    res, sf, cams, _, root = synth_car_sfm(tmp_path_factory)
    assert res.ok, res.reason
    m = res.registered
    images = np.stack([seqio.read_rgb(p) for p in seqio.list_frames(root / "frames" / "images")])
    D, conf = dense_depth(images, res.K, res.R, res.T, res.points3D, DenseConfig(threads=2), m)
    s = align_poses_sim3(res.R[m], res.T[m], cams["R"][sf][m], cams["T"][sf][m])["s"]
    with np.load(root / "gt" / seqio.FRAMES) as z:
        gt, obj = z["depth"][sf], z["mask"][sf]
    obj &= m[:, None, None]
    valid = D > 0
    assert valid[obj].mean() >= 0.9
    assert abs_rel(s * D, gt, obj & valid) < 0.02
    np.testing.assert_array_equal(conf > 0, valid)


@pytest.mark.slow
def test_patch_match_on_the_sfm_model(tmp_path_factory, tmp_path):
    """COLMAP PatchMatch on the kept SfM model: accurate where pycolmap has CUDA; elsewhere the
    workspace is prepared and pycolmap's own error says why it cannot run."""
    res, sf, cams, _, root = synth_car_sfm(tmp_path_factory)
    assert res.ok and Path(res.model_dir, "images.bin").exists()
    args = (res.model_dir, root / "frames" / "images", tmp_path / "dense", res.image_names, (240, 320))
    if not patch_match_available():
        with pytest.raises((RuntimeError, ValueError), match="requires CUDA"):
            patch_match_depth(*args)
        assert (tmp_path / "dense" / "sparse").is_dir() and (tmp_path / "dense" / "images").is_dir()
        return
    D, conf = patch_match_depth(*args)  # pragma: no cover (needs a CUDA build of pycolmap)
    m = res.registered
    s = align_poses_sim3(res.R[m], res.T[m], cams["R"][sf][m], cams["T"][sf][m])["s"]
    with np.load(root / "gt" / seqio.FRAMES) as z:
        gt, obj = z["depth"][sf], z["mask"][sf] & m[:, None, None]
    valid = D > 0
    assert valid[obj].mean() >= 0.8
    assert abs_rel(s * D, gt, obj & valid) < 0.02
