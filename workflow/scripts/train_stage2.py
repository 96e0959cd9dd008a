"""Wire: VpDR-Net stage 2 (vpdr.train.train_stage2): Phi_pcl on the frozen stage-1 network."""

from pathlib import Path

from vpdr.config import from_dict
from vpdr.data import list_usable_stores
from vpdr.log import setup_logging
from vpdr.train import TrainConfig, train_stage2

sm = snakemake  # noqa: F821 (injected by Snakemake)
setup_logging(sm.log[0])
usable = set(map(str, list_usable_stores(sm.input.stores, sm.input.get("quality"))))
pairs = [(s, c) for s, c in zip(sm.input.stores, sm.input.clouds, strict=True) if s in usable]
out = Path(sm.output[0])
train_stage2([s for s, _ in pairs], [c for _, c in pairs], sm.input.stage1, out,
             from_dict(TrainConfig, sm.params.train, "train"), seed=sm.params.seed,
             log_csv=out.with_name("stage2_losses.csv"))
