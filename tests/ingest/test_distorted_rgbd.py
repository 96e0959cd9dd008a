"""RGBD with a distorted lens: the depth maps stored for tracking are undistorted like the colour
frames (nearest-neighbour), so depth and colour stay registered (issue 7, undistortion)."""

import cv2
import numpy as np

from vpdr.frames import FramesConfig
from vpdr.geometry import intrinsics_matrix
from vpdr.io import sequence as seqio
from vpdr.reconstruct.pipeline import extract_sequence_frames, read_depth_frames

Hs, Ws = 120, 160
Kd = intrinsics_matrix(120.0, 120.0, 80.3, 59.6)
DIST = {"k1": -0.25, "k2": 0.06, "p1": 0.001, "p2": -0.0015}


def _distort(img, interp):
    """The capture through the lens: each distorted pixel shows the pinhole image at its undistorted point."""
    v, u = np.mgrid[0:Hs, 0:Ws].astype(np.float64)
    dvec = np.array([DIST[k] for k in ("k1", "k2", "p1", "p2")])
    pts = np.stack([u.ravel(), v.ravel()], 1)[:, None]
    und = cv2.undistortPoints(pts, Kd, dvec, P=Kd)[:, 0].reshape(Hs, Ws, 2).astype(np.float32)
    return cv2.remap(img, und[..., 0], und[..., 1], interp)


def test_depth_of_a_distorted_rgbd_sequence_is_undistorted_with_the_colour(tmp_path):
    v, u = np.mgrid[0:Hs, 0:Ws].astype(np.float32)
    grey = (127 + 60 * np.sin(u / 6.0) + 60 * np.cos(v / 7.0)).astype(np.float32)
    depth_mm = (800 + 6 * u + 4 * v).astype(np.float32)  # a slanted plane in the pinhole image, mm
    seq = tmp_path / "seq"
    (seq / seqio.RGB_DIR).mkdir(parents=True)
    (seq / seqio.DEPTH_DIR).mkdir()
    for i in range(3):
        rgb = np.repeat(np.clip(_distort(grey, cv2.INTER_LINEAR), 0, 255).astype(np.uint8)[..., None], 3, 2)
        seqio.write_rgb(seq / seqio.RGB_DIR / seqio.frame_name(i), rgb)
        d = _distort(depth_mm, cv2.INTER_NEAREST).astype(np.uint16)
        cv2.imwrite(str(seq / seqio.DEPTH_DIR / seqio.frame_name(i)), d)
    seqio.write_intrinsics(seq / seqio.INTRINSICS, Kd, Ws, Hs, distortion=DIST)

    frames = tmp_path / "frames"
    kept = extract_sequence_frames(seq, "rgbd", frames, FramesConfig(max_frames=None, select_sharpest=False))
    K_new = seqio.read_intrinsics(frames / seqio.INTRINSICS)["K"]
    D = read_depth_frames(seq, kept["source_frame"].to_numpy(), (Hs, Ws))  # metres
    # expected: the pinhole depth seen through K_new (the undistorted colour frames' camera)
    A = (Kd @ np.linalg.inv(K_new))[:2]
    expect = cv2.warpAffine(depth_mm, A, (Ws, Hs), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP) / 1000.0
    inner = (slice(10, -10), slice(10, -10))
    err = np.abs(D[0] - expect)[inner]
    raw = np.abs(seqio.read_depth_png(seq / seqio.DEPTH_DIR / seqio.frame_name(0)) - expect)[inner]
    assert np.median(err) < 0.004  # within a pixel of the plane's 6 mm/px slope
    assert np.median(raw) > 5 * np.median(err)
    # nearest-neighbour: every stored depth is one of the sensor's values (no blending)
    assert np.isin(np.round(D[0][D[0] > 0] * 1000), np.unique(_distort(depth_mm, cv2.INTER_NEAREST))).all()
