"""Wire: write a sequence's ground truth as a Zarr store (vpdr.synth.write_oracle_store)."""

from vpdr.log import setup_logging
from vpdr.synth import write_oracle_store

sm = snakemake  # noqa: F821 (injected by Snakemake)
setup_logging(sm.log[0])
write_oracle_store(
    sm.input.sequence, sm.input.ground_truth, sm.output[0], category=sm.wildcards.category,
    sequence=sm.wildcards.sequence, modality=sm.params.modality, seed=sm.params.seed,
)
