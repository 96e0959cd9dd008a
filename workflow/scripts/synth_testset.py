"""Wire: render a category's single-image test set (vpdr.synth.generate_testset)."""

from vpdr.config import from_dict
from vpdr.log import redirect_fds, setup_logging
from vpdr.synth import SynthConfig, generate_testset

sm = snakemake  # noqa: F821 (injected by Snakemake)
setup_logging(sm.log[0])
with redirect_fds(sm.log[0]):
    generate_testset(
        sm.wildcards.category, sm.output[0], from_dict(SynthConfig, sm.params.synth, "synth"),
        seed=sm.params.seed, n_images=sm.params.n_images,
    )
