"""Wire: ground-truth point cloud of one reconstructed sequence (vpdr.reconstruct.pipeline)."""

import json
import logging

from vpdr.config import from_dict
from vpdr.log import setup_logging
from vpdr.reconstruct.fuse import FuseConfig
from vpdr.reconstruct.pipeline import fuse_store_cloud

sm = snakemake  # noqa: F821 (injected by Snakemake)
setup_logging(sm.log[0])
cfg = from_dict(FuseConfig, sm.params.fuse, "fuse")
cfg.threads = sm.threads  # the rule's threads: frames back-projected at once
info = fuse_store_cloud(sm.input.store, sm.output[0], cfg,
                        ground_truth=sm.input.get("ground_truth"))
logging.getLogger("vpdr").info("fused cloud: %s", json.dumps(info))
