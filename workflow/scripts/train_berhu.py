"""Wire: BerHu-Net depth baseline (vpdr.baselines.train.train_berhu)."""

from pathlib import Path

from vpdr.baselines.train import BaselineConfig, train_berhu
from vpdr.config import from_dict
from vpdr.data import list_usable_stores
from vpdr.log import setup_logging
from vpdr.models import ModelConfig
from vpdr.train import TrainConfig
from vpdr.train.stage1 import data_config

sm = snakemake  # noqa: F821 (injected by Snakemake)
setup_logging(sm.log[0])
out = Path(sm.output[0])
stores = [str(s) for s in list_usable_stores(sm.input.stores, sm.input.get("quality"))]
model_cfg = from_dict(ModelConfig, sm.params.model, "model")
views = data_config(model_cfg, from_dict(TrainConfig, sm.params.views, "train"))  # VpDR-Net's training views
cloud_of = dict(zip(map(str, sm.input.stores), sm.input.get("clouds") or [], strict=False))
clouds = [cloud_of[s] for s in stores] if views.needs_clouds else None
train_berhu(stores, out, model_cfg,
            from_dict(BaselineConfig, sm.params.baselines, "baselines"), seed=sm.params.seed,
            log_csv=out.with_name("losses.csv"), views=views, clouds=clouds)
