"""Export a store to transforms.json / COLMAP text and read it back (our importers and pycolmap)."""

import numpy as np
import pytest

from vpdr.export import export_colmap_text, export_transforms_json
from vpdr.geometry import intrinsics_matrix, look_at, project, transform_points
from vpdr.ingest import ingest_sequence, read_colmap_text_model, read_transforms_json
from vpdr.io import SequenceData, write_store
from vpdr.io import sequence as seqio

H, W, N = 24, 32, 4


@pytest.fixture
def store(tmp_path, rng):
    ang = np.linspace(0, np.pi / 2, N)
    eye = np.stack([3 * np.cos(ang), 3 * np.sin(ang), np.full(N, 0.5)], axis=1)
    R, T = look_at(eye, np.zeros((N, 3)))
    K = intrinsics_matrix(30.0, 31.0, 15.2, 11.7)
    images = rng.integers(0, 255, (N, H, W, 3), dtype=np.uint8)
    data = SequenceData(
        K=np.repeat(K[None], N, 0),
        R=R,
        T=T,
        D=np.ones((N, H, W), np.float32),
        D_conf=np.ones((N, H, W), np.float32),
        images=images,
        frame_ids=np.array([0, 3, 5, 9]),
        category="chair",
        sequence="s0",
        source="colmap",
        units="sfm-units",
    )
    path = tmp_path / "s0.zarr"
    write_store(path, data)
    return path, data


def test_transforms_json_round_trip(store, tmp_path):
    path, data = store
    out = export_transforms_json(path, tmp_path / "ns")
    back = read_transforms_json(out)
    assert back["names"] == [f"images/{seqio.frame_name(int(f))}" for f in data.frame_ids]
    np.testing.assert_allclose(back["R"], data.R, atol=1e-12)
    np.testing.assert_allclose(back["T"], data.T, atol=1e-12)
    np.testing.assert_allclose(back["K"], data.K, atol=1e-12)
    # and through the whole ingest: images and cameras identical
    summary = ingest_sequence(tmp_path / "ns", tmp_path / "seq", tmp_path / "gt")
    assert summary["layout"] == "nerfstudio" and summary["n_frames"] == N
    rgb = [seqio.read_rgb(f) for f in seqio.list_frames(tmp_path / "seq" / "rgb")]
    np.testing.assert_array_equal(np.stack(rgb), data.images)
    gt = seqio.read_cameras(tmp_path / "gt" / "cameras.npz")
    np.testing.assert_allclose(gt["R"], data.R, atol=1e-12)
    np.testing.assert_allclose(gt["T"], data.T, atol=1e-12)
    np.testing.assert_allclose(seqio.read_intrinsics(tmp_path / "seq" / "intrinsics.json")["K"], data.K[0])


def test_colmap_text_round_trip_and_pycolmap(store, tmp_path):
    pycolmap = pytest.importorskip("pycolmap")
    path, data = store
    pts = np.array([[0.1, -0.2, 0.3], [0.0, 0.0, 0.0]])
    model = export_colmap_text(path, tmp_path / "colmap", points=pts)
    back = read_colmap_text_model(model)
    np.testing.assert_allclose(back["R"], data.R, atol=1e-12)
    np.testing.assert_allclose(back["T"], data.T, atol=1e-12)
    np.testing.assert_allclose(back["K"], data.K, atol=1e-12)

    # COLMAP itself reads the model: same poses, and its projection is ours + 0.5 pixel
    rec = pycolmap.Reconstruction(str(model))
    assert rec.num_images() == N and rec.num_points3D() == 2 and rec.num_cameras() == 1
    for img in rec.images.values():
        i = back["names"].index(img.name)
        M = img.cam_from_world().matrix() if callable(img.cam_from_world) else img.cam_from_world.matrix()
        np.testing.assert_allclose(M[:, :3], data.R[i], atol=1e-9)
        np.testing.assert_allclose(M[:, 3], data.T[i], atol=1e-9)
        cam = rec.cameras[img.camera_id]
        Xc = transform_points(data.R[i], data.T[i], pts)
        uv, _ = project(data.K[i], Xc)
        uv_colmap = np.asarray(cam.img_from_cam(Xc))
        np.testing.assert_allclose(uv_colmap, uv + 0.5, atol=1e-9)


def test_export_empty_store_raises(tmp_path):
    z = np.zeros
    write_store(
        tmp_path / "bad.zarr",
        SequenceData(
            K=z((0, 3, 3)),
            R=z((0, 3, 3)),
            T=z((0, 3)),
            D=z((0, H, W), np.float32),
            D_conf=z((0, H, W), np.float32),
            images=z((0, H, W, 3), np.uint8),
            frame_ids=z((0,), np.int64),
            category="c",
            sequence="s",
            source="colmap",
            units="sfm-units",
            quality={"failure": "SfM failed: test"},
        ),
    )
    with pytest.raises(ValueError, match="reconstruction failed: SfM failed"):
        export_transforms_json(tmp_path / "bad.zarr", tmp_path / "out")
