import pytest

from vpdr.models import ModelConfig


def test_paper_preset_is_resnet50_at_240x320():
    c = ModelConfig.paper()
    assert (c.height, c.width, c.base_width, c.blocks) == (240, 320, 64, (3, 4, 6))
    assert c.hc_hw == (60, 80)  # res2's resolution, stride 4
    assert c.depth_channels[-1] == 64  # the 64-channel map at input resolution (supp. A.2)
    assert (c.n_support, c.pcl_points_train, c.pcl_points_test) == (10_000, (1_000, 10_000), 10_000)


def test_toy_default_is_a_quarter_of_240x320():
    c = ModelConfig()
    assert (c.height * 4, c.width * 4) == (240, 320)
    assert c.hc_hw == (15, 20)


def test_dict_round_trip_and_unknown_key():
    c = ModelConfig.paper(rotation="quat", depth_branch=False)
    d = c.to_dict()
    assert isinstance(d["blocks"], list)
    assert ModelConfig.from_dict(d) == c
    with pytest.raises(ValueError, match="unknown key.*'widht'"):
        ModelConfig.from_dict({"widht": 3})


@pytest.mark.parametrize("kw, match", [
    (dict(rotation="euler"), "rotation"),
    (dict(blocks=(1, 1)), "blocks"),
    (dict(pcl_points_train=(10, 5)), "pcl_points_train"),
    (dict(depth_dropout=1.0), "depth_dropout"),
])
def test_invalid_values_are_named(kw, match):
    with pytest.raises(ValueError, match=match):
        ModelConfig(**kw)
