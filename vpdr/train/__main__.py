"""``python -m vpdr.train stage1|stage2 ...``: the two training stages from the command line.

The network, training and augmentation options come from the ``model:``, ``train:`` and
``augment:`` sections of a config YAML (each optional; unknown keys are refused by name).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch loads OpenMP (see vpdr/cli.py)

import yaml  # noqa: E402

from vpdr.config import from_dict  # noqa: E402
from vpdr.log import setup_logging  # noqa: E402


def _sections(path) -> dict:
    d = yaml.safe_load(Path(path).read_text()) if path else {}
    return d or {}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m vpdr.train", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="stage", required=True)
    for name in ("stage1", "stage2"):
        p = sub.add_parser(name, help=f"train {name}")
        p.add_argument("--config", type=Path, default=None,
                       help="YAML with model:, train:, augment: sections")
        p.add_argument("--stores", nargs="+", required=True, type=Path, help="training Zarr stores")
        p.add_argument("--out", required=True, type=Path, help="checkpoint to write")
        p.add_argument("--log-csv", type=Path, default=None, help="loss CSV")
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
        if name == "stage2":
            p.add_argument("--clouds", nargs="+", required=True, type=Path,
                           help="GT clouds (PLY), one per store")
            p.add_argument("--stage1", required=True, type=Path, help="stage-1 checkpoint")
    args = ap.parse_args(argv)
    import torch

    from vpdr.augment import AugmentConfig
    from vpdr.models import ModelConfig
    from vpdr.train import TrainConfig, train_stage1, train_stage2

    if args.threads:
        torch.set_num_threads(args.threads)
    c = _sections(args.config)
    where = str(args.config) if args.config else "config"
    cfg = from_dict(TrainConfig, c.get("train"), f"{where}: train")
    if args.stage == "stage1":
        train_stage1(args.stores, args.out, from_dict(ModelConfig, c.get("model"), f"{where}: model"), cfg,
                     from_dict(AugmentConfig, c.get("augment"), f"{where}: augment"), seed=args.seed,
                     log_csv=args.log_csv)
    else:
        train_stage2(args.stores, args.clouds, args.stage1, args.out, cfg, seed=args.seed,
                     log_csv=args.log_csv)
    return 0


if __name__ == "__main__":
    setup_logging()
    sys.exit(main())
