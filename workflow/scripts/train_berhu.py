"""Wire: BerHu-Net depth baseline (vpdr.baselines.train.train_berhu)."""

from pathlib import Path

from vpdr.baselines.train import BaselineConfig, train_berhu
from vpdr.config import from_dict
from vpdr.data import list_usable_stores
from vpdr.log import setup_logging
from vpdr.models import ModelConfig

sm = snakemake  # noqa: F821 (injected by Snakemake)
setup_logging(sm.log[0])
out = Path(sm.output[0])
train_berhu(list_usable_stores(sm.input.stores, sm.input.get("quality")), out,
            from_dict(ModelConfig, sm.params.model, "model"),
            from_dict(BaselineConfig, sm.params.baselines, "baselines"), seed=sm.params.seed,
            log_csv=out.with_name("losses.csv"))
