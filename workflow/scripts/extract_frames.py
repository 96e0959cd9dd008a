"""Wire: frames of one sequence at the working resolution (vpdr.reconstruct.pipeline)."""

from vpdr.config import from_dict
from vpdr.frames import FramesConfig
from vpdr.log import setup_logging
from vpdr.reconstruct.pipeline import extract_sequence_frames

sm = snakemake  # noqa: F821 (injected by Snakemake)
setup_logging(sm.log[0])
extract_sequence_frames(sm.input[0], sm.params.modality, sm.output[0],
                        from_dict(FramesConfig, sm.params.frames, "frames"))
