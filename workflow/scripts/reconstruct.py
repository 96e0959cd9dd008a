"""Wire: (K, g, D) store of one sequence -- COLMAP + dense depth (rgb) or RGBD tracking (rgbd).

A sequence whose input is bad (recorded by extract_frames, or found here: depth in the wrong
units, RGB/depth counts that differ) gets an empty store with the reason; the job succeeds.
"""

from pathlib import Path

from vpdr.config import from_dict
from vpdr.log import redirect_fds, setup_logging
from vpdr.reconstruct import pipeline
from vpdr.reconstruct.dense import DenseConfig
from vpdr.reconstruct.rgbd import RGBDConfig
from vpdr.reconstruct.sfm import SfMConfig

sm = snakemake  # noqa: F821 (injected by Snakemake)
setup_logging(sm.log[0])
c, s, modality = sm.wildcards.category, sm.wildcards.sequence, sm.params.modality
Path(sm.output.work).mkdir(parents=True, exist_ok=True)
failure = pipeline.read_failure(sm.input.frames)
try:
    with redirect_fds(sm.log[0]):
        if failure:
            raise ValueError(failure)
        if modality == "rgb":
            sfm = from_dict(SfMConfig, sm.params.sfm, "sfm")
            sfm.threads = sm.threads  # the rule's threads reach pycolmap
            dense = from_dict(DenseConfig, sm.params.dense, "dense")
            dense.threads = sm.threads
            pipeline.reconstruct_rgb(sm.input.frames, sm.output.store, sm.output.work, c, s, sfm, dense,
                                     log_path=sm.log[0])
        else:
            pipeline.reconstruct_rgbd(sm.input.sequence, sm.input.frames, sm.output.store, c, s,
                                      from_dict(RGBDConfig, sm.params.rgbd, "rgbd"))
except (ValueError, FileNotFoundError) as e:
    reason = str(e) if str(e).startswith("bad input") else f"bad input: {e}"
    pipeline.failed_store(sm.output.store, c, s, modality, reason)
    pipeline.log.error("%s/%s: %s", c, s, reason)
