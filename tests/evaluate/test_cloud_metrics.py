"""cloud_metrics (mVIoU, mD_pcl over test images): hand cases, and the same numbers with 1 or 2 workers."""

import dataclasses

import numpy as np

from vpdr.evaluate.run import EvalConfig, cloud_metrics


def _clouds(rng, n_images=6, n=3000):
    gt = [rng.standard_normal((n, 3)) * [1.0, 0.5, 0.3] + [0, 0, 4] for _ in range(n_images)]
    pred = [g + 0.02 * rng.standard_normal(g.shape) for g in gt]
    return gt, pred


def test_identical_clouds_give_viou_one_and_zero_distance(rng):
    gt, _ = _clouds(rng)
    m = cloud_metrics(gt, [g.copy() for g in gt], True, EvalConfig(), np.random.default_rng(0))
    assert m["mVIoU"] == 1.0 and m["mD_pcl"] == 0.0 and m["n_images"] == len(gt)


def test_sfm_scale_is_removed_by_zeta_but_not_for_metric_data(rng):
    gt, _ = _clouds(rng, n_images=2)
    doubled = [2.0 * g for g in gt]  # an SfM prediction at twice the scale
    sfm = cloud_metrics(gt, doubled, False, EvalConfig(), np.random.default_rng(0))
    metric = cloud_metrics(gt, doubled, True, EvalConfig(), np.random.default_rng(0))
    assert sfm["mVIoU"] > 0.999 and sfm["mD_pcl"] < 1e-9
    assert metric["mVIoU"] < 0.2


def test_an_empty_prediction_counts_as_viou_zero(rng):
    gt, pred = _clouds(rng, n_images=2)
    m = cloud_metrics(gt, [pred[0], np.zeros((0, 3))], True, EvalConfig(), np.random.default_rng(0))
    assert m["mVIoU"] < 0.5 * 1.0 + 1e-9 and np.isfinite(m["mD_pcl"])


def test_two_workers_give_the_same_numbers_as_one(rng):
    gt, pred = _clouds(rng)
    cfg = EvalConfig(max_points=2000)  # subsampling draws from the shared rng: they must stay in image order
    one = cloud_metrics(gt, pred, False, cfg, np.random.default_rng(5))
    two = cloud_metrics(gt, pred, False, dataclasses.replace(cfg, threads=2), np.random.default_rng(5))
    assert one == two
    assert 0.3 < one["mVIoU"] < 1.0 and 0 < one["mD_pcl"] < 0.1
