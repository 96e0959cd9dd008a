"""Wire: quality verdict of one reconstructed sequence (vpdr.reconstruct.pipeline.assess_store)."""

from vpdr.config import from_dict
from vpdr.log import setup_logging
from vpdr.reconstruct.pipeline import assess_store
from vpdr.reconstruct.quality import QualityConfig

sm = snakemake  # noqa: F821 (injected by Snakemake)
setup_logging(sm.log[0])
assess_store(sm.input.store, sm.output[0], from_dict(QualityConfig, sm.params.quality, "quality"),
             sm.wildcards.category, sm.wildcards.sequence, ground_truth=sm.input.get("ground_truth"))
