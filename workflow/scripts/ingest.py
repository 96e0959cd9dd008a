"""Wire: one user capture -> the project's sequence layout (vpdr.ingest.ingest_sequence).

A capture that cannot be read (unknown layout, missing pose or depth files, depth in the wrong
units) is recorded as the sequence's failure, with the reason naming the file and the fix; the
job succeeds, so the other sequences' results are untouched and the quality report names it.
"""

from pathlib import Path

from vpdr.config import from_dict
from vpdr.ingest import IngestConfig, ingest_sequence
from vpdr.log import setup_logging
from vpdr.reconstruct.pipeline import log, record_failure

sm = snakemake  # noqa: F821 (injected by Snakemake)
setup_logging(sm.log[0])
Path(sm.output.ground_truth).mkdir(parents=True, exist_ok=True)  # empty when there are no reference poses
try:
    info = ingest_sequence(sm.input[0], sm.output.sequence, sm.output.ground_truth, layout=sm.params.layout,
                           cfg=from_dict(IngestConfig, sm.params.ingest, "ingest"))
    log.info("ingested %s: %s", sm.input[0], info)
except (ValueError, FileNotFoundError) as e:
    record_failure(sm.output.sequence, f"bad input: {e}")
