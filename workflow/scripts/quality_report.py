"""Wire: the dataset-wide reconstruction quality table."""

from vpdr.log import setup_logging
from vpdr.reconstruct.pipeline import quality_report

sm = snakemake  # noqa: F821 (injected by Snakemake)
setup_logging(sm.log[0])
quality_report(sm.input, sm.output[0])
