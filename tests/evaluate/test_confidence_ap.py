"""AP of the confidences (the posest table's AP_eR / AP_eC, and the learning bench's) against AP
worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest

from vpdr.evaluate.run import EvalConfig, confidence_ap
from vpdr.evaluate.testsets import TestSet as EvalTestSet


def test_confidence_ap_ranks_only_the_scored_images():
    # five images; the first is not scored (its camera is 100 from the object, its confidence the
    # highest): neither its distance nor its confidence may count. The scored cameras are 2 away.
    n = 5
    T = np.tile([0.0, 0.0, 2.0], (n, 1))
    T[0] = [0.0, 0.0, 100.0]
    test = np.array([False, True, True, True, True])
    ts = EvalTestSet(name="single-image", images=np.zeros((n, 2, 2, 3), np.uint8), K=np.tile(np.eye(3), (n, 1, 1)),
                 R=np.tile(np.eye(3), (n, 1, 1)), T=T, fit=~test, test=test, instance=np.zeros(n, int))
    e_R = np.array([10.0, 40.0, 20.0, 50.0])  # accurate (< 30 deg): 1 0 1 0
    e_C = np.array([0.1, 0.2, 0.9, 0.3])  # accurate (< 0.25 x 2 = 0.5): 1 1 0 1
    conf = np.array([1.0, 0.9, 0.8, 0.1, 0.2])
    ap = confidence_ap(ts, e_R, e_C, conf, conf, EvalConfig())
    # e_R ranked 1 0 0 1: precision 1/1 at the first hit, 2/4 at the second -> (1 + 0.5) / 2
    assert ap["AP_eR"] == pytest.approx(0.75)
    # e_C in confidence order (0.9, 0.8, 0.2, 0.1): 1 1 1 0 -> every hit before the miss
    assert ap["AP_eC"] == pytest.approx(1.0)
    assert (ap["accurate_R"], ap["accurate_C"]) == (0.5, 0.75)
    # ranks of the confidences 4 3 1 2; of minus e_R 4 2 3 1 (sum of squared differences 6): rho
    # 1 - 6 * 6 / (4 * 15); minus e_C ranks as the confidences do: 1
    assert ap["rho_R"] == pytest.approx(0.4)
    assert ap["rho_C"] == pytest.approx(1.0)
    # one confidence for every image puts nothing in order
    flat = confidence_ap(ts, e_R, e_C, np.ones(n), np.ones(n), EvalConfig())
    assert np.isnan(flat["rho_R"]) and np.isnan(flat["rho_C"])
