import numpy as np
import pytest

from vpdr.metrics import cumulative_rms


def test_cumulative_rms_hand_computed():
    err = np.array([3.0, 1.0, 2.0, 4.0])
    key = np.array([3.0, 1.0, 2.0, 4.0])
    frac, rms = cumulative_rms(err, key, n_points=4)
    np.testing.assert_allclose(frac, [0.25, 0.5, 0.75, 1.0])
    np.testing.assert_allclose(rms, [1.0, np.sqrt(2.5), np.sqrt(14 / 3), np.sqrt(7.5)])
    _, rms_conf = cumulative_rms(err, -key, descending=True, n_points=4)
    np.testing.assert_allclose(rms_conf, rms)


def test_cumulative_rms_shape_error():
    with pytest.raises(ValueError, match="equal non-empty"):
        cumulative_rms([1.0], [1.0, 2.0])
