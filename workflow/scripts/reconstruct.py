"""Wire: (K, g, D) store of one sequence -- COLMAP + dense depth (rgb) or RGBD tracking (rgbd)."""

from pathlib import Path

from vpdr.config import from_dict
from vpdr.log import redirect_fds, setup_logging
from vpdr.reconstruct import pipeline
from vpdr.reconstruct.dense import DenseConfig
from vpdr.reconstruct.rgbd import RGBDConfig
from vpdr.reconstruct.sfm import SfMConfig

sm = snakemake  # noqa: F821 (injected by Snakemake)
setup_logging(sm.log[0])
c, s = sm.wildcards.category, sm.wildcards.sequence
Path(sm.output.work).mkdir(parents=True, exist_ok=True)
with redirect_fds(sm.log[0]):
    if sm.params.modality == "rgb":
        sfm = from_dict(SfMConfig, sm.params.sfm, "sfm")
        sfm.threads = sm.threads  # the rule's threads reach pycolmap
        dense = from_dict(DenseConfig, sm.params.dense, "dense")
        dense.threads = sm.threads
        pipeline.reconstruct_rgb(sm.input.frames, sm.output.store, sm.output.work, c, s, sfm, dense,
                                 log_path=sm.log[0])
    else:
        pipeline.reconstruct_rgbd(sm.input.sequence, sm.input.frames, sm.output.store, c, s,
                                  from_dict(RGBDConfig, sm.params.rgbd, "rgbd"))
