"""EfficientNet-Lite0: the shipped ImageNet weights load key for key, classify real photos sensibly and
give a recorded output on a fixed input; the trunk's stride-4/8/16 outputs feed VpDR-Net and VPNet."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import torch

import vpdr.models.efficientnet as eff
from vpdr.baselines.vpnet import VPNet
from vpdr.geometry import intrinsics_matrix
from vpdr.models import (
    EfficientNetLite0,
    EfficientNetLite0Trunk,
    ModelConfig,
    ResNetTrunk,
    VpDRNet,
    build_trunk,
    count_parameters,
)
from vpdr.train import load_model, save_checkpoint

# ImageNet-1k class indices used below
DESK, DINING_TABLE, LIBRARY, RESTAURANT, FILING_CABINET = 526, 532, 624, 762, 553
PEDESTAL, TRIUMPHAL_ARCH, BELL_TOWER, MONASTERY, CHURCH = 708, 873, 442, 663, 497
KITCHEN_CLASSES = {DESK, DINING_TABLE, LIBRARY, RESTAURANT, FILING_CABINET}
TEMPLE_CLASSES = {PEDESTAL, TRIUMPHAL_ARCH, BELL_TOWER, MONASTERY, CHURCH}


@pytest.fixture(scope="module")
def state() -> dict[str, torch.Tensor]:
    return eff.pretrained_state_dict()


@pytest.fixture(scope="module")
def classifier(state) -> EfficientNetLite0:
    net = EfficientNetLite0()
    net.load_state_dict(state, strict=True)
    return net.eval()


def _normalize(rgb: torch.Tensor) -> torch.Tensor:
    mean = torch.tensor(eff.INPUT_MEAN).view(1, 3, 1, 1)
    std = torch.tensor(eff.INPUT_STD).view(1, 3, 1, 1)
    return (rgb - mean) / std


def fixed_input(h: int = 224, w: int = 224) -> torch.Tensor:
    """A deterministic colourful (1, 3, h, w) RGB image in [0, 1] made of sine patterns."""
    y = torch.linspace(0, 1, h)[:, None].expand(h, w)
    x = torch.linspace(0, 1, w)[None].expand(h, w)
    r = 0.5 + 0.5 * torch.sin(2 * math.pi * (3 * x + 2 * y))
    g = 0.5 + 0.5 * torch.sin(2 * math.pi * 5 * x * y + 1.0)
    b = 0.5 + 0.5 * torch.cos(8 * math.pi * (x - y))
    return torch.stack([r, g, b])[None]


def test_weights_load_strictly_key_for_key(state):
    assert str(eff.weights_path()).endswith("efficientnet-lite0-57934424.pth")
    net = EfficientNetLite0()
    assert sorted(net.state_dict()) == sorted(state) and len(state) == 296
    result = net.load_state_dict(state, strict=True)
    assert not result.missing_keys and not result.unexpected_keys
    assert sum(v.numel() for v in state.values()) == 4_694_073  # 4.69 M, BN statistics included
    assert count_parameters(net) == 4_652_008
    for name, v in net.state_dict().items():
        assert torch.equal(v, state[name]), name


def test_block_table_matches_the_shipped_shapes(state):
    """Kernel sizes, expansion ratios and channels of LITE0_STAGES agree with the file's tensors."""
    specs = eff.lite0_blocks()
    assert len(specs) == 16
    assert [s.stride for s in specs] == [1, 2, 1, 2, 1, 2, 1, 1, 1, 1, 1, 2, 1, 1, 1, 1]
    for i, s in enumerate(specs):
        mid = s.cin * s.expand
        assert tuple(state[f"_blocks.{i}._depthwise_conv.weight"].shape) == (mid, 1, s.kernel, s.kernel)
        assert tuple(state[f"_blocks.{i}._project_conv.weight"].shape) == (s.cout, mid, 1, 1)
        assert (f"_blocks.{i}._expand_conv.weight" in state) == (s.expand != 1)
    assert tuple(state["_conv_stem.weight"].shape) == (32, 3, 3, 3)
    assert tuple(state["_conv_head.weight"].shape) == (1280, 320, 1, 1)
    blocks = EfficientNetLite0()._blocks
    assert [b.residual for b in blocks] == [s.stride == 1 and s.cin == s.cout for s in specs]
    bn = blocks[3]._bn1
    assert (bn.eps, bn.momentum) == (1e-3, 0.01)


@pytest.mark.parametrize("size, k, s, pad", [(224, 3, 2, (0, 1)), (60, 5, 2, (1, 2)), (15, 3, 2, (1, 1)),
                                             (15, 5, 1, (2, 2)), (8, 1, 1, (0, 0))])
def test_tensorflow_same_padding(size, k, s, pad):
    assert eff.same_padding(size, k, s) == pad
    conv = eff.SameConv2d(1, 1, k, s)
    assert conv(torch.zeros(1, 1, size, size)).shape[-1] == math.ceil(size / s)


def test_fixed_input_gives_recorded_logits(classifier):
    """Recorded once from this implementation after the real-photo checks below passed."""
    with torch.no_grad():
        logits = classifier(_normalize(fixed_input()))[0]
    assert logits.topk(5).indices.tolist() == [906, 885, 392, 723, 641]  # Windsor tie, velvet, ...
    recorded = {906: 7.9968, 885: 5.6540, 392: 5.6186, 723: 4.5334, 641: 4.2081, 0: 0.7740, 500: -2.0554}
    for cls, value in recorded.items():
        assert float(logits[cls]) == pytest.approx(value, abs=2e-3), cls


def _photo(path, rotate: bool = False) -> torch.Tensor:
    """A photo as the classifier was trained: centre square, area-resized to 224x224, (1, 3, 224, 224)."""
    im = cv2.imread(str(path), cv2.IMREAD_COLOR)[:, :, ::-1]
    if rotate:  # the temple photos are stored on their side
        im = np.rot90(im, 1)
    h, w = im.shape[:2]
    s = min(h, w)
    im = im[(h - s) // 2:(h - s) // 2 + s, (w - s) // 2:(w - s) // 2 + s]
    im = cv2.resize(np.ascontiguousarray(im), (224, 224), interpolation=cv2.INTER_AREA)
    return torch.from_numpy(im).permute(2, 0, 1).float()[None] / 255.0


@pytest.mark.shared_data
def test_real_photos_are_classified_sensibly(classifier, shared_data):
    """A kitchen with a table and magazines, a plaster temple: plausible ImageNet answers, also mirrored."""
    kitchen = shared_data / "7scenes_redkitchen_000-149"
    temple = shared_data / "middlebury_templeSR"
    cases = [(_photo(kitchen / "frame-000000.color.jpg"), KITCHEN_CLASSES, {DESK, DINING_TABLE}),
             (_photo(kitchen / "frame-000050.color.jpg"), KITCHEN_CLASSES, {DESK}),
             (_photo(temple / "templeSR0001.png", rotate=True), TEMPLE_CLASSES, {PEDESTAL, TRIUMPHAL_ARCH}),
             (_photo(temple / "templeSR0009.png", rotate=True), TEMPLE_CLASSES, {PEDESTAL, MONASTERY})]
    images = torch.cat([torch.cat([im, im.flip(-1)]) for im, _, _ in cases])  # photo, mirrored, ...
    with torch.no_grad():
        logits = classifier(_normalize(images)).view(len(cases), 2, -1)
    for (_, plausible, in_top5), lo in zip(cases, logits, strict=True):
        assert {int(lo[0].argmax()), int(lo[1].argmax())} <= plausible
        assert in_top5 <= set(lo[0].topk(5).indices.tolist())
        # a mirrored photo shows the same things: nearly the same logits
        assert float(torch.corrcoef(lo)[0, 1]) > 0.95


@pytest.mark.parametrize("hw", [(60, 80), (96, 128)])
def test_trunk_outputs_are_the_stride_4_8_16_stages(hw, classifier):
    trunk = EfficientNetLite0Trunk(pretrained=False)
    trunk.load_pretrained(classifier.state_dict())
    trunk.eval()
    assert trunk.channels == (24, 40, 112) and len(trunk._blocks) == 11
    x = _normalize(fixed_input(*hw))
    with torch.no_grad():
        f = trunk(x)
        ref = classifier.stem(x)
        for b in classifier._blocks[:11]:
            ref = b(ref)
    H, W = hw
    for key, s, c in zip(("res2", "res3", "res4"), (4, 8, 16), trunk.channels, strict=True):
        assert tuple(f[key].shape) == (1, c, math.ceil(H / s), math.ceil(W / s)), key
    torch.testing.assert_close(f["res4"], ref)  # the classifier's own block 10


def test_trunk_gradients_reach_the_stem():
    torch.manual_seed(0)
    trunk = build_trunk(ModelConfig(trunk="efficientnet_lite0", height=60, width=80))
    f = trunk(_normalize(torch.rand(2, 3, 60, 80)))
    (f["res2"].square().mean() + f["res3"].square().mean() + f["res4"].square().mean()).backward()
    g = trunk._conv_stem.weight.grad
    assert g is not None and torch.isfinite(g).all() and float(g.abs().sum()) > 0


def test_config_trunk_choice_and_normalization():
    with pytest.raises(ValueError, match="trunk.*resnet_variant.*efficientnet_lite0.*'vgg'"):
        ModelConfig(trunk="vgg")
    with pytest.raises(ValueError, match="no ImageNet weights exist for trunk 'resnet_variant'"):
        ModelConfig(pretrained=True)
    assert ModelConfig().trunk == "resnet_variant" and not ModelConfig().trunk_pretrained
    assert ModelConfig.paper().trunk == "resnet_variant"
    assert isinstance(build_trunk(ModelConfig(base_width=8)), ResNetTrunk)
    c = ModelConfig(trunk="efficientnet_lite0")
    assert c.trunk_pretrained
    assert not ModelConfig(trunk="efficientnet_lite0", pretrained=False).trunk_pretrained
    # the trunk's statistics win whatever input_mean/std say (they are the ResNet variant's)
    assert c.input_normalization == ((0.5, 0.5, 0.5), (0.5, 0.5, 0.5))
    assert ModelConfig().input_normalization == ((0.485, 0.456, 0.406), (0.229, 0.224, 0.225))
    assert ModelConfig.from_dict(c.to_dict()) == c and c.to_dict()["trunk"] == "efficientnet_lite0"


def _small(**kw) -> ModelConfig:
    return ModelConfig(trunk="efficientnet_lite0", height=96, width=128, hc_channels=16,
                       vp_channels=(16, 16, 16), depth_channels=(8, 8), pcl_width=16, pcl_blocks=(1, 1),
                       n_support=32, pcl_points_train=(10, 50), pcl_points_test=50, **kw)


def test_vpdr_net_with_efficientnet_trunk(state):
    cfg = _small()
    torch.manual_seed(0)
    net = VpDRNet(cfg).eval()
    assert torch.equal(net.trunk._blocks[10]._project_conv.weight, state["_blocks.10._project_conv.weight"])
    assert torch.equal(net.mean.flatten(), torch.full((3,), 0.5))
    B = 2
    K = torch.from_numpy(intrinsics_matrix(100.0, 100.0, 63.5, 47.5)).float().expand(B, 3, 3).clone()
    with torch.no_grad():
        out = net(torch.rand(B, 3, 96, 128), K)
    shapes = {"R": (B, 3, 3), "T": (B, 3), "sigma_R": (B,), "sigma_T": (B,), "depth": (B, 96, 128),
              "sigma_depth": (B, 96, 128), "hc": (B, 16, 24, 32), "S": (B, 32, 3), "delta": (B, 32),
              "P_global": (B, 50, 3)}
    for k, s in shapes.items():
        assert tuple(out[k].shape) == s, k
    R = out["R"]
    torch.testing.assert_close(R @ R.transpose(1, 2), torch.eye(3).expand(B, 3, 3), atol=1e-5, rtol=0)
    vp = VPNet(cfg)
    assert tuple(vp(torch.rand(B, 3, 96, 128))["logits"].shape) == (B, 3, 24) and vp.trunk.channels[-1] == 112


def test_checkpoint_round_trip_does_not_read_the_weights_again(tmp_path, monkeypatch):
    cfg = _small()
    torch.manual_seed(0)
    net = VpDRNet(cfg)
    with torch.no_grad():  # weights that differ from the ImageNet ones, as after training
        net.trunk._conv_stem.weight.add_(0.01)
    net.eval()
    path = tmp_path / "stage1.pt"
    save_checkpoint(path, net, cfg, 7, {"stage": 1})

    def no_read():
        raise AssertionError("the ImageNet weights were read again")

    monkeypatch.setattr(eff, "pretrained_state_dict", no_read)
    model, ck = load_model(path, expect=cfg)
    assert model.config == cfg and ck["model_config"]["trunk"] == "efficientnet_lite0" and ck["step"] == 7
    x = torch.rand(1, 3, 96, 128)
    with torch.no_grad():
        torch.testing.assert_close(model(x)["R"], net(x)["R"])
        torch.testing.assert_close(model.trunk._conv_stem.weight, net.trunk._conv_stem.weight)
