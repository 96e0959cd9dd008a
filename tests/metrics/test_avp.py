"""AVP (Pascal3D+'s average viewpoint precision, supplementary B.2) on hand-computable rankings."""

from __future__ import annotations

import numpy as np
import pytest

from vpdr.metrics.pose import average_viewpoint_precision, azimuth_bins, voc_ap


def test_azimuth_bins_are_centred_on_zero_and_wrap():
    az = [0.0, 44.9, 45.0, 134.9, 135.0, 224.9, 225.0, 314.9, 359.9, -10.0, 370.0]
    assert azimuth_bins(az, 4).tolist() == [0, 0, 1, 1, 2, 2, 3, 3, 0, 0, 0]
    assert azimuth_bins([7.4, 7.5, 352.5, 352.4], 24).tolist() == [0, 1, 0, 23]


def test_voc_ap_is_the_area_under_the_precision_envelope():
    # precision 1, 1/2, 2/3, 1/2 at recall 1/4 .. 1: the envelope is 1, 2/3, 2/3, 1/2
    assert voc_ap([0.25, 0.5, 0.75, 1.0], [1.0, 0.5, 2 / 3, 0.5]) == pytest.approx((1 + 2 / 3 + 2 / 3 + 0.5) / 4)


def _avp(correct_in_rank_order, n_bins=4):
    """Objects ranked as given (confidence decreasing), each right or wrong by one bin."""
    c = np.asarray(correct_in_rank_order, bool)
    gt = np.zeros(len(c))
    return average_viewpoint_precision(-np.arange(len(c)), gt, np.where(c, 10.0, 180.0), n_bins)


def test_avp_of_hand_computed_rankings():
    assert _avp([True, True, True]) == pytest.approx(1.0)
    assert _avp([False, False]) == 0.0
    # precision 1, 1/2, 2/3, 1/2 at recall 1/4, 1/2, 3/4, 1 -> (1 + 2/3 + 2/3 + 1/2) / 4 = 17/24
    assert _avp([True, False, True, False]) == pytest.approx(17 / 24)
    # the confident one right: 1/2 x 1 + 1/2 x 1/2; the confident one wrong: 1/2 x 1/2 + 1/2 x 1/2
    assert _avp([True, False]) == pytest.approx(0.75)
    assert _avp([False, True]) == pytest.approx(0.5)
    assert average_viewpoint_precision([], [], [], 4) == 0.0


def test_avp_ranks_by_confidence_and_bins_by_resolution():
    gt = np.array([0.0, 90.0, 180.0, 270.0])
    pred = np.array([30.0, 90.0, 220.0, 270.0])  # 30 and 40 degrees off for the first and third
    conf = np.array([0.9, 0.1, 0.8, 0.2])  # ... which are the most confident
    assert average_viewpoint_precision(conf, gt, pred, 4) == pytest.approx(1.0)  # 90-degree bins: all right
    # 8 bins of 45 degrees: 30 leaves bin 0 (edge 22.5), 220 leaves bin 4 (edge 202.5)
    assert azimuth_bins(pred, 8).tolist() == [1, 2, 5, 6] and azimuth_bins(gt, 8).tolist() == [0, 2, 4, 6]
    # ranked: wrong, wrong, right, right -> precision 0, 0, 1/3, 1/2 -> envelope 1/2 everywhere
    assert average_viewpoint_precision(conf, gt, pred, 8) == pytest.approx(0.5)
    # the same objects ranked the other way: right, right, wrong, wrong -> 1, 1, 2/3, 1/2
    assert average_viewpoint_precision(-conf, gt, pred, 8) == pytest.approx((1 + 1 + 2 / 3 + 0.5) / 4)
    with pytest.raises(ValueError, match=r"expected \(N,\)"):
        average_viewpoint_precision(conf, gt[:2], pred, 8)
