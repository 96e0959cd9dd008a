"""Wire: the qualitative figures 3, 5 and 6 (vpdr.evaluate.figures.write_figures)."""

from vpdr.config import from_dict
from vpdr.evaluate.figures import CategoryFigureInputs, FigureConfig, write_figures
from vpdr.evaluate.run import EvalConfig
from vpdr.log import setup_logging

sm = snakemake  # noqa: F821 (injected by Snakemake)
setup_logging(sm.log[0])
categories = [
    CategoryFigureInputs(
        category=c, modality=sm.params.modalities[c], checkpoint=sm.input[f"vpdr__{c}"],
        testset_dir=sm.input.get(f"testset__{c}"),
        heldout_sequences=list(sm.input.get(f"heldout_sequences__{c}", [])),
        heldout_ground_truth=list(sm.input.get(f"heldout_ground_truth__{c}", [])))
    for c in sm.params.categories]
o = sm.output
write_figures(categories, o.viewpoints, o.depth_maps, o.completion,
              cfg=from_dict(EvalConfig, sm.params.evaluate, "evaluate"),
              fig_cfg=from_dict(FigureConfig, sm.params.figures, "figures"), seed=sm.params.seed)
