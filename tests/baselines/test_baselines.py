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


def test_viewpoint_angles_turn_a_front_back_flip_into_an_azimuth_change(rng):
    """baselines.vpnet_angles: viewpoint: for upright cameras round an object, turning the object by
    180 deg about the vertical moves the azimuth bin by half a turn and leaves the other two bins;
    in the camera convention the same flip changes all three angles. Both round-trip within half a
    bin per angle."""
    from vpdr.geometry import level_camera, look_at

    az = rng.uniform(0, 2 * np.pi, 300)
    el = rng.uniform(0.1, 0.6, 300)
    eye = 3 * np.stack([np.cos(az) * np.cos(el), np.sin(az) * np.cos(el), np.sin(el)], 1)
    R, _ = look_at(eye, np.zeros(3))
    ring = np.stack([np.cos(az), np.sin(az), 0 * az], 1)
    F = level_camera(look_at(ring, np.zeros(3))[0])  # horizontal cameras: up is exactly world z
    assert np.rad2deg(geodesic_angle(level_camera(R)[None], F[None]))[0] < 3.0  # the tilted ones agree
    flip = np.diag([-1.0, -1.0, 1.0])  # 180 deg about world z
    b, bf = matrix_to_bins(R, 24, F), matrix_to_bins(R @ flip, 24, F)
    np.testing.assert_array_equal(bf[:, :2], b[:, :2])
    np.testing.assert_array_equal((bf[:, 2] - b[:, 2]) % 24, 12)
    c, cf = matrix_to_bins(R), matrix_to_bins(R @ flip)
    assert np.mean((c != cf).all(1)) > 0.5
    for frame in (None, F):
        R2 = bins_to_matrix(matrix_to_bins(R, 24, frame), 24, frame)
        assert np.rad2deg(geodesic_angle(R, R2)).max() < 3 * 7.5 + 1e-6
        np.testing.assert_array_equal(matrix_to_bins(R2, 24, frame), matrix_to_bins(R, 24, frame))
    # an upright camera's in-plane angle sits at a bin centre, not on an edge
    assert np.median(np.rad2deg(geodesic_angle(R, bins_to_matrix(b, 24, F)))) < \
        np.median(np.rad2deg(geodesic_angle(R, bins_to_matrix(c))))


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
        first = first if first is not None else float(loss.detach())
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss.detach()) < 0.5 * first


def test_vpnet_grid_pooling_sees_where_things_are():
    """model.vp_pool reaches VPNet's head too: with 1 cell a feature on the left of the map and the
    same feature on the right give the same logits; a 3x3 grid tells them apart."""
    x = torch.zeros(2, 8, 6, 6)
    x[0, :, :, :2] = 1.0
    x[1, :, :, -2:] = 1.0
    logits = {}
    for pool in (1, 3):
        torch.manual_seed(0)
        net = VPNet(ModelConfig(height=32, width=32, base_width=8, vp_pool=pool), load_pretrained=False).eval()
        c = net.trunk.channels[-1]
        assert net.head.in_features == c * pool**2
        net.trunk.forward = lambda _, c=c: {"res4": x[:, :1].expand(2, c, 6, 6)}  # the pooling alone
        with torch.no_grad():
            logits[pool] = net(torch.zeros(2, 3, 32, 32))["logits"]
    torch.testing.assert_close(logits[1][0], logits[1][1])
    assert (logits[3][0] - logits[3][1]).abs().max() > 1e-3


def test_vpnet_phi_vp_head_is_vpdr_nets_phi_vp():
    """baselines.vpnet_head: phi_vp: VPNet's layers between trunk and output are VpDR-Net's hypercolumn
    and Phi_vp blocks, name for name and shape for shape, computing the same features from the same
    weights (so that a frozen-trunk comparison trains the same layers in both networks)."""
    from vpdr.models import VpDRNet

    cfg = ModelConfig(height=32, width=32, base_width=8, hc_channels=16, vp_channels=(16, 24, 24), vp_pool=3)
    torch.manual_seed(0)
    vpdr = VpDRNet(cfg, load_pretrained=False).eval()
    torch.manual_seed(1)
    vp = VPNet(cfg, load_pretrained=False, head="phi_vp").eval()
    src = vpdr.state_dict()
    shared = {k: v for k, v in vp.state_dict().items() if not k.startswith("head.")}
    names = {k: k.replace("blocks.", "vp.blocks.", 1) if k.startswith("blocks.") else k for k in shared}
    assert all(src[names[k]].shape == v.shape for k, v in shared.items())
    assert any(k.startswith("hypercolumn.") for k in shared) and any(k.startswith("blocks.") for k in shared)
    vp.load_state_dict({**vp.state_dict(), **{k: src[names[k]] for k in shared}})
    assert vp.head.in_features == 24 * 3**2
    seen = {}  # the pooled features each network's output layer reads
    vpdr.vp.fc.register_forward_hook(lambda m, i, o: seen.update(vpdr=i[0]))
    vp.head.register_forward_hook(lambda m, i, o: seen.update(vpnet=i[0]))
    x = torch.rand(2, 3, 32, 32)
    with torch.no_grad():
        vpdr(x), vp(x)
    assert seen["vpnet"].shape == (2, 24 * 9)
    torch.testing.assert_close(seen["vpnet"], seen["vpdr"], rtol=0, atol=0)
    with pytest.raises(ValueError, match="head must be one of"):
        VPNet(cfg, load_pretrained=False, head="mlp")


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


def test_frame_batches_are_the_stores_frames_with_the_given_poses(tmp_path, rng):
    """The baselines' batches (read through the frame cache) equal the stores' frames resized by
    frame_to_input, with the absolute poses passed in, and are a pure function of (seed, step)."""
    from vpdr.baselines.train import FrameBatches
    from vpdr.data.pairs import frame_to_input
    from vpdr.io import SequenceData, open_store, write_store

    N, H, W = 5, 24, 32
    stores, poses = [], []
    for k in range(2):
        R = random_rotation(rng, N)
        T = rng.normal(size=(N, 3))
        write_store(tmp_path / f"{k}.zarr", SequenceData(
            K=np.tile(np.array([[30.0, 0, 15.5], [0, 30.0, 11.5], [0, 0, 1]]), (N, 1, 1)), R=R, T=T,
            D=rng.uniform(1, 3, (N, H, W)).astype(np.float32), D_conf=rng.uniform(0, 1, (N, H, W)).astype(np.float32),
            images=rng.integers(0, 255, (N, H, W, 3), dtype=np.uint8), frame_ids=np.arange(N), category="car",
            sequence=f"s{k}", source="ground-truth", units="metres"))
        stores.append(tmp_path / f"{k}.zarr")
        poses.append((random_rotation(rng, N), rng.normal(size=(N, 3))))  # "aligned" poses, not the store's
    fb = FrameBatches(stores, poses, 12, 16, 6, seed=3, n_steps=4)
    for step in range(3):
        b = fb[step]
        assert b["image"].shape == (6, 3, 12, 16) and b["R"].shape == (6, 3, 3)
        draw = np.random.default_rng([3, step])
        for j in range(6):
            i = int(draw.integers(2))
            f = int(draw.integers(N))
            fr = open_store(stores[i]).frame(f)
            ref = frame_to_input(fr["image"], fr["K"], 12, 16, fr["D"], fr["D_conf"])
            for key in ("image", "depth", "conf", "K"):
                assert torch.equal(b[key][j], ref[key]), (step, j, key)
            np.testing.assert_allclose(b["R"][j].numpy(), poses[i][0][f], atol=1e-6)
        for key in b:
            assert torch.equal(b[key], fb[step][key])  # from the cache now: the same batch
    assert "R" not in FrameBatches(stores, None, 12, 16, 2, seed=0, n_steps=1)[0]  # BerHu: no poses
