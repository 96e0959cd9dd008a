"""Tiny generated sequences shared by the synth tests (60x80 pixels, 6 frames)."""

from __future__ import annotations

import pytest

from vpdr.synth import SynthConfig, generate_sequence


def tiny_config(**kw) -> SynthConfig:
    base = dict(
        height=60,
        width=80,
        n_frames=(6, 6),
        max_step_deg=0.0,
        gt_points=4000,
        n_clutter=3,
        test_instances=2,
        test_render_height=120,
        test_render_width=160,
    )
    base.update(kw)
    return SynthConfig(**base)


@pytest.fixture(scope="session")
def tiny_cfg() -> SynthConfig:
    return tiny_config()


@pytest.fixture(scope="session")
def sequences(tmp_path_factory, tiny_cfg):
    """{category: (seq_dir, gt_dir, meta)} for one car and one chair sequence (seed 3, index 0)."""
    root = tmp_path_factory.mktemp("synth")
    out = {}
    for cat in ("car", "chair"):
        s, g = root / cat / "sequences" / "seq000", root / cat / "ground_truth" / "seq000"
        meta = generate_sequence(cat, 0, s, g, tiny_cfg, seed=3)
        out[cat] = (s, g, meta)
    return out
