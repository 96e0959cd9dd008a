"""Command line: ``python -m vpdr.synth {sequence,testset,oracle} --help``.

Every :class:`~vpdr.synth.config.SynthConfig` field is an option (``--height 60``,
``--n-frames 8 12``, ``--backdrop false``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import types
import typing

from vpdr.synth.config import SynthConfig


def _bool(s: str) -> bool:
    if s.lower() in ("1", "true", "yes", "on"):
        return True
    if s.lower() in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true/false, got {s!r}")


def _add_config_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("generator settings (SynthConfig fields)")
    hints = typing.get_type_hints(SynthConfig)
    for f in dataclasses.fields(SynthConfig):
        hint = hints[f.name]
        if typing.get_origin(hint) in (typing.Union, types.UnionType):  # "X | None": the option gives an X
            hint = next(a for a in typing.get_args(hint) if a is not type(None))
        opt = "--" + f.name.replace("_", "-")
        if hint is dict or typing.get_origin(hint) is dict:
            g.add_argument(opt, dest=f.name, type=json.loads, default=None, metavar="JSON",
                           help=f"a JSON object, default {f.default}")
        elif typing.get_origin(hint) is tuple:
            args = typing.get_args(hint)
            g.add_argument(
                opt,
                dest=f.name,
                type=args[0],
                nargs=len(args),
                default=None,
                metavar=tuple(a.__name__.upper() for a in args),
                help=f"default {f.default}",
            )
        else:
            g.add_argument(
                opt,
                dest=f.name,
                type=_bool if hint is bool else hint,
                default=None,
                help=f"default {f.default}",
            )


def _config(ns: argparse.Namespace) -> SynthConfig:
    kw = {
        f.name: getattr(ns, f.name)
        for f in dataclasses.fields(SynthConfig)
        if getattr(ns, f.name) is not None
    }
    return SynthConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in kw.items()})


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m vpdr.synth", description=__doc__.split("\n")[0])
    ap.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("sequence", help="render one walk-around (or --capture turntable) sequence + ground truth")
    p.add_argument("category", choices=("car", "chair"))
    p.add_argument("index", type=int, help="instance / sequence number in the category")
    p.add_argument("seq_dir", help="input sequence folder to write")
    p.add_argument("gt_dir", help="ground-truth folder to write")
    p.add_argument("--seed", type=int, default=0)
    _add_config_args(p)
    p = sub.add_parser("testset", help="render a category's single-image test set")
    p.add_argument("category", choices=("car", "chair"))
    p.add_argument("out_dir")
    p.add_argument("--n-images", type=int, default=16)
    p.add_argument("--seed", type=int, default=0)
    _add_config_args(p)
    p = sub.add_parser("oracle", help="write a sequence's ground truth as a Zarr store (random gauge)")
    p.add_argument("seq_dir")
    p.add_argument("gt_dir")
    p.add_argument("store_path")
    p.add_argument("--category", required=True)
    p.add_argument("--sequence", required=True)
    p.add_argument("--modality", choices=("rgb", "rgbd"), required=True)
    p.add_argument("--seed", type=int, default=0)
    ns = ap.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if ns.verbose else logging.WARNING,
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
    )
    from vpdr.synth import generate_sequence, generate_testset, write_oracle_store

    if ns.cmd == "sequence":
        meta = generate_sequence(ns.category, ns.index, ns.seq_dir, ns.gt_dir, _config(ns), seed=ns.seed)
        logging.getLogger(__name__).info(
            json.dumps({k: meta[k] for k in ("sequence", "n_frames", "object_size", "path_radius")})
        )
    elif ns.cmd == "testset":
        generate_testset(ns.category, ns.out_dir, _config(ns), seed=ns.seed, n_images=ns.n_images)
    else:
        write_oracle_store(
            ns.seq_dir,
            ns.gt_dir,
            ns.store_path,
            category=ns.category,
            sequence=ns.sequence,
            modality=ns.modality,
            seed=ns.seed,
        )


if __name__ == "__main__":
    main()
