"""Procedural object categories with full ground truth (stand-in for FreiburgCars, LDOS, Pascal3D).

- :func:`generate_sequence`: one walk-around or turntable sequence (RGB video, RGBD frames, intrinsics) of a
  new instance, plus its ground truth (cameras, clean depth, masks, mesh, dense points) kept apart;
- :func:`generate_testset`: single cropped images of unseen instances with poses for the
  network's standard intrinsics (Pascal3D-style);
- :func:`write_oracle_store`: a sequence's ground truth as a reconstruction-like Zarr store.

Canonical category frame: x forward, y left, z up, origin at the base centre, metres
(see :mod:`vpdr.synth.shapes`). ``python -m vpdr.synth --help`` exposes all three.
"""

from vpdr.synth.config import SynthConfig
from vpdr.synth.generate import CANONICAL_FRAME, generate_sequence, intrinsics_from_fov, make_instance_for
from vpdr.synth.oracle import canonical_to_store, render_oracle_sequence, write_oracle_store
from vpdr.synth.shapes import CATEGORIES
from vpdr.synth.testset import generate_testset

__all__ = [
    "CANONICAL_FRAME",
    "CATEGORIES",
    "SynthConfig",
    "generate_sequence",
    "generate_testset",
    "intrinsics_from_fov",
    "make_instance_for",
    "canonical_to_store",
    "render_oracle_sequence",
    "write_oracle_store",
]
