"""Wire: per-sequence similarity to a reference sequence by 3D cloud registration (VPNet + aligned)."""

import json

from vpdr.baselines.align import AlignConfig, align_clouds
from vpdr.config import from_dict
from vpdr.data import list_usable_stores
from vpdr.log import setup_logging
from vpdr.reconstruct.fuse import read_ply

sm = snakemake  # noqa: F821 (injected by Snakemake)
setup_logging(sm.log[0])
usable = set(map(str, list_usable_stores(sm.input.stores, sm.input.get("quality"))))
pairs = [(s, c) for s, c in zip(sm.input.stores, sm.input.clouds, strict=True) if s in usable]
sims = align_clouds([read_ply(c) for _, c in pairs], metric=sm.params.modality == "rgbd",
                    cfg=from_dict(AlignConfig, sm.params.align, "align"))
with open(sm.output[0], "w") as f:
    json.dump({s: {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in sim.items()}
               for (s, _), sim in zip(pairs, sims, strict=True)}, f, indent=1)
