"""Wire: frames of one sequence at the working resolution (vpdr.reconstruct.pipeline).

Bad input (unreadable video, too few frames, ...) is recorded as the sequence's failure instead of
failing the job, so the other sequences' results are untouched and the quality report names it.
"""

from vpdr.config import from_dict
from vpdr.frames import FramesConfig
from vpdr.log import setup_logging
from vpdr.reconstruct.pipeline import extract_sequence_frames, read_failure, record_failure

sm = snakemake  # noqa: F821 (injected by Snakemake)
setup_logging(sm.log[0])
failure = read_failure(sm.input[0])  # the ingest rule could not read the user's capture
try:
    if failure:
        raise ValueError(failure)
    extract_sequence_frames(sm.input[0], sm.params.modality, sm.output[0],
                            from_dict(FramesConfig, sm.params.frames, "frames"))
except (ValueError, FileNotFoundError) as e:
    record_failure(sm.output[0], str(e) if str(e).startswith("bad input") else f"bad input: {e}")
