"""Wire: render one synthetic sequence (vpdr.synth.generate_sequence)."""

from vpdr.config import from_dict
from vpdr.log import redirect_fds, setup_logging
from vpdr.synth import SynthConfig, generate_sequence

sm = snakemake  # noqa: F821 (injected by Snakemake)
setup_logging(sm.log[0])
with redirect_fds(sm.log[0]):
    generate_sequence(
        sm.wildcards.category, sm.params.index, sm.output.sequence, sm.output.ground_truth,
        from_dict(SynthConfig, sm.params.synth, "synth"), seed=sm.params.seed,
    )
