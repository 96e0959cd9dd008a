"""assess_store: the quality verdict with the generator's ground truth, with a user capture's
reference poses only (cameras.npz, no frames.npz), and with no reference at all."""

import json

import numpy as np
from scipy.spatial.transform import Rotation

from vpdr.geometry import intrinsics_matrix, look_at
from vpdr.io import SequenceData, write_store
from vpdr.io import sequence as seqio
from vpdr.reconstruct.pipeline import assess_store
from vpdr.reconstruct.quality import QualityConfig

N, H, W = 12, 12, 16


def _ring():
    ang = np.linspace(0, 1.5 * np.pi, N)
    eye = np.stack([2 * np.cos(ang), 2 * np.sin(ang), np.full(N, 0.5)], axis=1)
    return look_at(eye, np.zeros((N, 3)))


def _store(path, R, T, units="sfm-units"):
    q = {"method": "colmap", "n_input_frames": N, "n_registered": N, "registered_fraction": 1.0,
         "path_instability": 0.1}
    write_store(path, SequenceData(
        K=np.tile(intrinsics_matrix(20.0, 20.0, 7.5, 5.5), (N, 1, 1)), R=R, T=T,
        D=np.full((N, H, W), 2.0, np.float32), D_conf=np.ones((N, H, W), np.float32),
        images=np.zeros((N, H, W, 3), np.uint8), frame_ids=np.arange(N), category="car", sequence="s",
        source="colmap", units=units, quality=q))


def test_reference_poses_without_frames_give_pose_errors(tmp_path):
    Rg, Tg = _ring()
    # the reconstruction: the reference in another gauge (scale 0.3, rotated, shifted), with a known
    # 2-degree rotation error on every camera, about a random axis each
    G = Rotation.from_euler("xyz", [20, -35, 60], degrees=True).as_matrix()
    s, t = 0.3, np.array([1.0, -2.0, 0.5])
    axes = np.random.default_rng(0).normal(size=(N, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    noise = Rotation.from_rotvec(np.deg2rad(2.0) * axes).as_matrix()
    R = noise @ Rg @ G.T  # world' = s G world + t
    C = s * (np.einsum("nji,nj->ni", Rg, -Tg) @ G.T) + t
    T = -np.einsum("nij,nj->ni", R, C)
    _store(tmp_path / "s.zarr", R, T)
    gt = tmp_path / "gt"
    gt.mkdir()
    seqio.write_cameras(gt / seqio.CAMERAS, np.tile(np.eye(3), (N, 1, 1)), Rg, Tg, np.arange(N))
    row = assess_store(tmp_path / "s.zarr", tmp_path / "q.json", QualityConfig(min_frames=3), "car", "s",
                       ground_truth=gt)
    assert abs(row["rot_err_med_deg"] - 2.0) < 0.3
    assert row["centre_err_med_rel"] < 0.01  # centres are exact: only the rotations were perturbed
    assert abs(row["alignment_scale"] - 1 / s) < 0.01
    assert "depth_absrel_med" not in row  # no frames.npz: poses only
    assert json.loads((tmp_path / "q.json").read_text())["rot_err_med_deg"] == row["rot_err_med_deg"]


def test_an_empty_reference_folder_means_no_errors(tmp_path):
    R, T = _ring()
    _store(tmp_path / "s.zarr", R, T)
    (tmp_path / "gt").mkdir()  # a capture without reference poses
    row = assess_store(tmp_path / "s.zarr", tmp_path / "q.json", QualityConfig(min_frames=3), "car", "s",
                       ground_truth=tmp_path / "gt")
    assert row["status"] == "ok" and "rot_err_med_deg" not in row
