"""Wire: the paper's tables (CSV) and figure 4 from the per-category evaluations."""

from vpdr.evaluate.tables import write_tables
from vpdr.log import setup_logging

sm = snakemake  # noqa: F821 (injected by Snakemake)
setup_logging(sm.log[0])
o = sm.output
write_tables(sm.input, o.posest, o.ablation, o.completion, o.depth, o.depth_png)
