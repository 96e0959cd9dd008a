"""Table rows of a folder test set: predictions in another gauge are scored after T_G, and AVP reads
the T_G-aligned azimuths (supplementary B.2)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from vpdr.evaluate.run import EvalConfig, pose_metrics
from vpdr.evaluate.testsets import load_folder_testset
from vpdr.geometry import random_rotation, so3_exp
from vpdr.synth import SynthConfig, generate_testset


@pytest.fixture(scope="module")
def testset(tmp_path_factory):
    d = tmp_path_factory.mktemp("ts") / "testset"
    generate_testset("car", d, SynthConfig(gt_points=500, n_clutter=2, test_instances=2, test_render_height=120,
                                           test_render_width=160), seed=5, n_images=12)
    return load_folder_testset(d, size=(96, 128))


def _other_gauge(ts, rng):
    """The GT cameras in a frame X' = s R_g X + t (as an SfM-trained network's would be)."""
    s, Rg, t = 2.5, random_rotation(rng), rng.normal(size=3)
    return ts.R @ Rg.T, s * ts.T - (ts.R @ Rg.T) @ t


def test_predictions_in_another_gauge_score_zero_and_full_avp(testset):
    R, T = _other_gauge(testset, np.random.default_rng(0))
    m = pose_metrics(testset, R, T, np.ones(len(testset)), np.ones(len(testset)), False, EvalConfig())
    assert m["e_R"] < 1e-6 and m["e_C"] < 1e-6 and m["s_G"] == pytest.approx(1 / 2.5)
    assert all(m[f"AVP_{n}"] == pytest.approx(1.0) for n in (4, 8, 16, 24))
    assert m["n_images"] == 6


def test_avp_counts_the_test_images_turned_out_of_their_bin(testset):
    R, T = _other_gauge(testset, np.random.default_rng(1))
    # turn the cameras of three scored images by 100 degrees about the world's vertical (z) axis
    # (about the object: the camera centre moves with it), leaving the T_G half untouched
    turned = np.flatnonzero(testset.test)[:3]
    Rz = so3_exp(np.array([0.0, 0.0, np.deg2rad(100.0)]))
    R_gt, T_gt = testset.R.copy(), testset.T
    R_gt[turned] = testset.R[turned] @ Rz
    ts = dataclasses.replace(testset, R=R_gt, T=T_gt)
    conf = np.arange(len(ts), 0, -1).astype(float)  # the turned images rank first among the scored
    m = pose_metrics(ts, R, T, conf, conf, False, EvalConfig())
    # ranked: wrong, wrong, wrong, right, right, right -> precision 0, 0, 0, 1/4, 2/5, 1/2
    assert m["AVP_4"] == pytest.approx(0.5) and m["AVP_24"] == pytest.approx(0.5)
