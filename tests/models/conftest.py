"""A tiny network configuration shared by the model tests (builds and runs in milliseconds)."""

from __future__ import annotations

import pytest

from vpdr.models import ModelConfig


def tiny_config(**overrides) -> ModelConfig:
    kw = dict(height=32, width=40, base_width=8, blocks=(1, 1, 1), hc_channels=16, vp_channels=(16, 16, 16),
              depth_channels=(8, 8), pcl_width=16, pcl_blocks=(1, 1), n_support=32,
              pcl_points_train=(10, 50), pcl_points_test=50)
    kw.update(overrides)
    return ModelConfig(**kw)


@pytest.fixture
def make_config():
    """Factory: ``make_config(**overrides)`` -> a tiny ModelConfig."""
    return tiny_config
