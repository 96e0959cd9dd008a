"""Wire: VpDR-Net stage 1 (vpdr.train.train_stage1) on the stores that passed the quality gate."""

from pathlib import Path

from vpdr.augment import AugmentConfig
from vpdr.config import from_dict
from vpdr.data import list_usable_stores
from vpdr.log import setup_logging
from vpdr.models import ModelConfig
from vpdr.train import TrainConfig, train_stage1

sm = snakemake  # noqa: F821 (injected by Snakemake)
setup_logging(sm.log[0])
out = Path(sm.output[0])
stores = list_usable_stores(sm.input.stores, sm.input.get("quality"))
clouds = None
if sm.input.get("clouds"):  # object crops / background replacement: the usable stores' clouds
    cloud_of = dict(zip(map(str, sm.input.stores), sm.input.clouds, strict=True))
    clouds = [cloud_of[str(s)] for s in stores]
train_stage1(stores, out,
             from_dict(ModelConfig, sm.params.model, "model"), from_dict(TrainConfig, sm.params.train, "train"),
             from_dict(AugmentConfig, sm.params.augment, "augment"), seed=sm.params.seed,
             log_csv=out.with_name("stage1_losses.csv"), clouds=clouds)
