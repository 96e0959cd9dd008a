"""Fixtures of the augmentation tests: one torch thread, the ray-cast scene, a synthetic car sequence."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from augment_scenes import TexturedScene

from vpdr.geometry import intrinsics_matrix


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
