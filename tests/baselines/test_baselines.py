import numpy as np
import pytest
import torch

from vpdr.baselines.retrieval import ExemplarIndex
from vpdr.baselines.vpnet import VPNet, bins_to_matrix, matrix_to_bins, vpnet_loss
from vpdr.geometry import geodesic_angle, random_rotation
from vpdr.losses import berhu_loss
from vpdr.models.config import ModelConfig


def test_euler_bins_round_trip_within_half_a_bin(rng):
    R = random_rotation(rng, 500)
    R2 = bins_to_matrix(matrix_to_bins(R))
    # each of the three angles is off by at most half a bin (7.5 deg for the outer two)
    assert np.rad2deg(geodesic_angle(R, R2)).max() < 3 * 7.5 + 1e-6
    np.testing.assert_array_equal(matrix_to_bins(R2), matrix_to_bins(R))


def test_vpnet_shapes_and_loss_decreases():
    torch.manual_seed(0)
    net = VPNet(ModelConfig(height=32, width=32, base_width=8))
    x = torch.rand(3, 3, 32, 32)
    R = torch.from_numpy(random_rotation(np.random.default_rng(0), 3)).float()
    T = torch.randn(3, 3)
    out = net(x)
    assert out["logits"].shape == (3, 3, 24) and out["T"].shape == (3, 3)
    dec = net.decode(out)
    assert dec["R"].shape == (3, 3, 3) and ((dec["confidence"] > 0) & (dec["confidence"] <= 1)).all()
    opt = torch.optim.Adam(net.parameters(), 1e-3)
    first = None
    for _ in range(30):
        loss = sum(vpnet_loss(net(x), R, T).values())
        first = first if first is not None else float(loss)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss) < 0.5 * first


def test_berhu_hand_computed():
    pred = torch.tensor([[[1.0, 2.0, 11.0]]])
    target = torch.zeros(1, 1, 3)
    conf = torch.ones(1, 1, 3)
    target[...] = 20.0
    pred = target - torch.tensor([[[1.0, 2.0, 11.0]]])
    c = 0.2 * 11.0
    expect = (1.0 + 2.0 + (121 + c * c) / (2 * c)) / 3  # 1 and 2 are below c = 2.2
    assert float(berhu_loss(pred, target, conf)["loss_D"]) == pytest.approx(expect)


def test_retrieval_finds_the_same_image(rng):
    import cv2

    # smooth random images (structure at the scale of HOG cells), like objects, not pixel noise
    ims = [cv2.resize(rng.integers(0, 255, size=(6, 8, 3), dtype=np.uint8), (80, 60),
                      interpolation=cv2.INTER_CUBIC) for _ in range(12)]
    idx = ExemplarIndex(ims)
    noisy = [np.clip(im.astype(int) + rng.integers(-10, 10, im.shape), 0, 255).astype(np.uint8) for im in ims[:5]]
    np.testing.assert_array_equal(idx.query(noisy), np.arange(5))
