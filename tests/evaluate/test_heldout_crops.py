"""Held-out sequences cut as object-centred training views (vpdr.evaluate.testsets.crop_to_objects), and
the checkpoints' record of their views (vpdr.evaluate.run.checkpoint_views)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vpdr.data.crops import box_iou, mask_box
from vpdr.evaluate.run import checkpoint_views
from vpdr.evaluate.testsets import as_training_views, crop_to_objects, load_heldout_sequences
from vpdr.geometry import project, transform_points
from vpdr.synth import SynthConfig, generate_sequence


@pytest.fixture(scope="module")
def heldout(tmp_path_factory):
    root = tmp_path_factory.mktemp("heldout")
    cfg = SynthConfig(height=120, width=160, n_frames=(8, 8), max_step_deg=0.0, gt_points=3000)
    generate_sequence("car", 0, root / "seq", root / "gt", cfg, seed=2)
    return load_heldout_sequences([root / "seq"], [root / "gt"], frames_per_sequence=5, seed=0)


def test_held_out_frames_are_cut_to_the_mask_box(heldout):
    ts = crop_to_objects(heldout, 1.1, 48, 64)
    assert ts.images.shape == (5, 48, 64, 3) and ts.masks.shape == (5, 48, 64) and ts.depth.shape == (5, 48, 64)
    np.testing.assert_array_equal(ts.R, heldout.R)  # a crop changes K only
    for i in range(len(ts)):
        # the object's true cloud, through the crop's K and the unchanged pose, fills the crop as the mask
        uv, _ = project(ts.K[i], transform_points(ts.R[i], ts.T[i], ts.clouds[0]))
        proj = np.concatenate([uv.min(0) - 0.5, uv.max(0) + 0.5])
        assert box_iou(proj, mask_box(ts.masks[i])) > 0.9  # measured 0.94-0.98
        vs, us = np.nonzero(ts.masks[i])
        w = (us.max() - us.min() + 1) / 64
        h = (vs.max() - vs.min() + 1) / 48
        assert max(w, h) == pytest.approx(1 / 1.1, abs=0.03)  # the mask box, enlarged by the margin (0.906-0.917)
        # depth is cut with the image (nearest): every object pixel keeps a depth
        assert ts.depth[i][ts.masks[i]].min() > 0


def test_only_held_out_frames_of_crop_trained_checkpoints_are_cut(heldout):
    import dataclasses

    assert as_training_views(heldout, {"object_crop": False}, 48, 64) is heldout
    assert as_training_views(dataclasses.replace(heldout, name="single-image"),
                             {"object_crop": True, "crop_margin": 1.1}, 48, 64).images.shape == heldout.images.shape
    cut = as_training_views(heldout, {"object_crop": True, "crop_margin": 1.1}, 48, 64)
    np.testing.assert_array_equal(cut.images, crop_to_objects(heldout, 1.1, 48, 64).images)
    assert cut.images.shape[1:3] == (48, 64)


def test_checkpoint_views_must_agree(tmp_path):
    from vpdr.models import ModelConfig, VpDRNet
    from vpdr.train.checkpoint import save_checkpoint

    cfg = ModelConfig(height=30, width=40, base_width=8, hc_channels=16, vp_channels=(16, 16, 16),
                      depth_channels=(8, 8), pcl_width=32, n_support=64)
    torch.manual_seed(0)
    net = VpDRNet(cfg)
    paths = {}
    for name, views in (("a", {"object_crop": True, "crop_margin": 1.2}), ("b", {"object_crop": True,
                                                                               "crop_margin": 1.2}),
                        ("c", None), ("d", {"object_crop": False, "crop_margin": 1.1})):
        paths[name] = tmp_path / f"{name}.pt"
        save_checkpoint(paths[name], net, cfg, 1, {} if views is None else {"input": views})
    assert checkpoint_views({k: paths[k] for k in "ab"}) == {"object_crop": True, "crop_margin": 1.2}
    assert checkpoint_views({k: paths[k] for k in "cd"})["object_crop"] is False  # older ones: whole frames
    with pytest.raises(ValueError, match="different views"):
        checkpoint_views({k: paths[k] for k in "ac"})
