import numpy as np
import pytest

from vpdr.metrics import d_pcl, viou, zeta_scale


def test_viou_self_and_disjoint(rng):
    C = rng.uniform(size=(3000, 3))
    assert viou(C, C) == 1.0
    assert viou(C, C + 10.0) == 0.0
    # a cloud covering exactly the lower half of the grid (x < 0.5) has IoU 1/2
    half = C[C[:, 0] < 0.5]
    assert viou(C, half) == pytest.approx(0.5, abs=0.05)


def test_d_pcl_hand_computed():
    C = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    C_hat = np.array([[0.0, 0, 0.5]])
    # C -> C_hat: 0.5 and sqrt(1.25); C_hat -> C: 0.5
    expect = (0.5 + np.sqrt(1.25)) / 2 + 0.5
    assert d_pcl(C, C_hat, normalize=False) == pytest.approx(expect)
    assert d_pcl(C, C_hat) == pytest.approx(expect / 1.0)  # bbox diagonal of C is 1
    assert d_pcl(C, C) == 0.0


def test_zeta_undoes_a_scale(rng):
    C = rng.normal(size=(500, 3)) + [0, 0, 4]
    assert zeta_scale(C, C / 2.5) == pytest.approx(2.5)
