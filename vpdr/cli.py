"""The ``vpdr`` console script.

- ``vpdr predict --checkpoint CKPT --out DIR IMAGE|FOLDER|GLOB...``: prediction with a trained
  VpDR-Net on many images, in batches (files described in :func:`vpdr.predict.write_prediction`,
  one ``summary.csv`` / ``summary.json``: :func:`vpdr.predict.predict_files`). An image that cannot
  be predicted is reported and skipped; exit status 1 only when none could be.
- ``vpdr init-config DATA_ROOT [--out FILE]``: a complete config for a folder of captures
  (:mod:`vpdr.init_config`).

Bad arguments (a missing input or folder, a checkpoint that is not a VpDR-Net one or of another
config than ``--config``, an unreadable boxes or intrinsics file) print one line naming the file
and exit with status 2; nothing is written then.
"""

from __future__ import annotations

import argparse
import glob
import logging
import os
import shlex
import sys
from pathlib import Path

# Before torch loads OpenMP: idle OpenMP threads sleep instead of spinning. On a shared machine
# (more runnable processes than cores) spinning threads made a 2-thread forward/backward 10x
# slower than a 1-thread one (measured: 5.3 s vs 0.48 s at load ~10 on 2 cores; 0.64 s passive).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import yaml  # noqa: E402

from vpdr.config import from_dict  # noqa: E402
from vpdr.log import setup_logging  # noqa: E402

log = logging.getLogger(__name__)


class UsageError(Exception):
    """An error in the command's inputs: reported in one line, exit status 2."""


def _model_config_from_yaml(path):
    from vpdr.models import ModelConfig

    path = Path(path)
    if not path.exists():
        raise UsageError(f"{path}: config file not found")
    try:
        d = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as e:
        raise UsageError(f"{path}: not valid YAML ({e})") from e
    try:
        return from_dict(ModelConfig, d.get("model") or {}, where=f"{path}: model")
    except (TypeError, ValueError) as e:
        raise UsageError(str(e)) from e


def _input_images(specs) -> list[Path]:
    """Image files from the command line: files, folders (their images, sorted by name) and glob
    patterns (sorted; ``**`` recurses), in the order given, each file once."""
    from vpdr.predict import IMAGE_SUFFIXES

    out: list[Path] = []
    for spec in specs:
        p = Path(spec)
        if p.is_dir():
            found = sorted(f for f in p.iterdir() if f.is_file() and f.suffix.lower() in IMAGE_SUFFIXES)
            if not found:
                raise UsageError(f"{p}: folder holds no images ({', '.join(IMAGE_SUFFIXES)})")
        elif p.is_file():
            found = [p]
        elif glob.has_magic(spec):
            found = sorted(Path(f) for f in glob.glob(spec, recursive=True) if Path(f).is_file())
            if not found:
                raise UsageError(f"{spec}: pattern matches no file")
        elif p.exists():
            raise UsageError(f"{p}: not a file")
        else:
            raise UsageError(f"{p}: image not found")
        out += found
    seen: set[Path] = set()
    return [p for p in out if not (p.resolve() in seen or seen.add(p.resolve()))]


def predict_main(args) -> int:
    from vpdr.io.sequence import read_intrinsics
    from vpdr.predict import SUMMARY_CSV, check_box, check_unique_stems, predict_files, read_boxes
    from vpdr.train.checkpoint import load_model

    if args.out.exists() and not args.out.is_dir():
        raise UsageError(f"{args.out}: --out exists and is not a folder")
    if args.batch < 1:
        raise UsageError(f"--batch: expected >= 1, got {args.batch}")
    images = _input_images(args.images)
    try:
        check_unique_stems(images)
        intrinsics = read_intrinsics(args.intrinsics) if args.intrinsics is not None else None
        boxes, box_errors = read_boxes(args.boxes) if args.boxes is not None else ({}, {})
    except (FileNotFoundError, ValueError) as e:
        raise UsageError(str(e)) from e
    if args.box is not None:
        try:  # one box for every image
            boxes = {p.name: check_box(args.box) for p in images}
        except ValueError as e:
            raise UsageError(f"--box: {e}") from e
    expect = _model_config_from_yaml(args.config) if args.config else None
    try:
        model, ck = load_model(args.checkpoint, expect=expect)
    except FileNotFoundError as e:
        raise UsageError(f"{args.checkpoint}: checkpoint not found") from e
    except ValueError as e:  # CheckpointError names the file
        raise UsageError(str(e)) from e
    if intrinsics is None and args.focal is None:
        log.info("no intrinsics given: assuming the training cameras' (K_train) at the network resolution")
    rows = predict_files(model, ck, images, args.out, checkpoint=args.checkpoint, boxes=boxes,
                         box_errors=box_errors, intrinsics=intrinsics, focal=args.focal, tau=args.tau,
                         seed=args.seed, batch=args.batch, fuse=args.fuse)
    failed = [r for r in rows if r["status"] != "ok"]
    if len(failed) == len(rows):
        print(f"vpdr predict: error: none of the {len(rows)} image(s) could be predicted "
              f"(reasons in {args.out / SUMMARY_CSV}); first: {failed[0]['image']}: {failed[0]['reason']}",
              file=sys.stderr)
        return 1
    return 0


def init_config_main(args) -> int:
    from vpdr.init_config import config_text, init_config, scan_data_root

    if args.out is not None and args.out.exists() and not args.force:
        raise UsageError(f"{args.out}: exists; give another --out or --force to overwrite it")
    try:
        scans = scan_data_root(args.data_root)
        config = init_config(args.data_root, heldout_fraction=args.heldout_fraction, seed=args.seed, scans=scans)
    except ValueError as e:
        raise UsageError(str(e)) from e
    text = config_text(config, scans)
    if args.out is None:
        sys.stdout.write(text)
        return 0
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    for name, c in config["categories"].items():
        log.info("category %s: %s, %d training + %d held-out sequences%s", name, c["modality"],
                 c["n_train_sequences"], c["n_heldout_sequences"],
                 f", test set {c['testset']}" if "testset" in c else "")
    run_dir = args.out.parent.resolve()
    snakefile = Path(__file__).resolve().parents[1] / "Snakefile"  # the repository's, for a source checkout
    snakemake = Path(sys.executable).with_name("snakemake")
    cmd = [str(snakemake) if snakemake.exists() else "snakemake", "-j2",
           "-s", str(snakefile) if snakefile.exists() else "<vpdr>/Snakefile", "-d", str(run_dir)]
    if args.out.name != "config.yaml":  # -d reads RUN/config.yaml by itself
        cmd += ["--configfile", str(args.out.resolve())]
    log.info("wrote %s; run the DAG (results under %s) with:\n  %s", args.out, run_dir, shlex.join(cmd))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="vpdr",
                                     description="VpDR-Net: learning 3D object categories from videos")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser(
        "predict", help="viewpoint, depth and point cloud from single images",
        description="Predict, per image, the viewpoint (<stem>_viewpoint.json), depth and its confidence "
                    "(<stem>_depth.png, <stem>_depth_sigma.png: uint16, 1000 x network units; <stem>_depth_vis.png) "
                    "and the completed point cloud (<stem>_cloud.ply, camera frame), at the network's input "
                    "resolution, plus summary.csv / summary.json: one row per image. An image that cannot be "
                    "predicted is reported (its row says why) and skipped. Exit status: 0 when at least one "
                    "image was predicted, 1 when none could be, 2 for bad arguments (nothing is written then).")
    p.add_argument("--checkpoint", required=True, type=Path, help="trained VpDR-Net checkpoint (.pt)")
    p.add_argument("--out", required=True, type=Path, help="output folder (created)")
    p.add_argument("--config", type=Path, default=None,
                   help="config YAML whose model: section the checkpoint must match (refused otherwise)")
    cam = p.add_mutually_exclusive_group()
    cam.add_argument("--intrinsics", type=Path, default=None,
                     help="intrinsics.json (width, height, fx, fy, cx, cy) of all the images (an image of "
                          "another size is skipped)")
    cam.add_argument("--focal", type=float, default=None,
                     help="focal length in pixels of the images as given (principal point at the centre)")
    p.add_argument("--fuse", action="store_true",
                   help="also write <stem>_cloud_fused.ply: the completed cloud merged with the depth cloud")
    p.add_argument("--tau", type=float, default=0.5,
                   help="completed cloud: support points with mass >= tau / M (default 0.5)")
    p.add_argument("--seed", type=int, default=0, help="seed of each image's test-time leave-out sampling")
    box = p.add_mutually_exclusive_group()
    box.add_argument("--box", type=float, nargs=4, default=None, metavar=("X0", "Y0", "X1", "Y1"),
                     help="the object's box in every image, (0, 0) = the image's top-left corner, (W, H) its "
                          "bottom-right: the network sees it enlarged and cut as its training views were "
                          "(default: the whole image)")
    box.add_argument("--boxes", type=Path, default=None, metavar="FILE",
                     help='boxes per image: JSON {"<image>": [x0, y0, x1, y1], ...} or CSV rows image,x0,y0,x1,y1; '
                          "<image> the file name or its stem, corner coordinates as --box; images without an "
                          "entry are shown whole")
    p.add_argument("--batch", type=int, default=16, help="images read and run at once (default 16)")
    p.add_argument("-q", "--quiet", action="store_true", help="only warnings and errors")
    p.add_argument("images", nargs="+", metavar="IMAGE",
                   help="image files, folders of images, or glob patterns (quoted; ** recurses)")
    p.set_defaults(func=predict_main)

    p = sub.add_parser(
        "init-config", help="a complete config for a folder of your own captures",
        description="Write a config for DATA_ROOT/<category>/<sequence>/: categories from the folder names, "
                    "modality rgbd where every sequence has depth (else rgb), the last sequences (in name order) "
                    "held out, categories.<c>.testset where DATA_ROOT/<c>/testset/ exists. The config is complete "
                    "and sets replace_workflow_config: true, so the workflow's config.yaml (the toy demo) is not "
                    "merged into it. Without --out it is printed.")
    p.add_argument("data_root", type=Path, metavar="DATA_ROOT", help="folder of <category>/<sequence>/ folders")
    p.add_argument("--out", type=Path, default=None,
                   help="config file to write (e.g. RUN/config.yaml: then `snakemake -s <vpdr>/Snakefile -d RUN` "
                        "reads it)")
    p.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    p.add_argument("--heldout-fraction", type=float, default=0.2,
                   help="share of each category's sequences held out of training (default 0.2; at least one "
                        "when there are two or more)")
    p.add_argument("--seed", type=int, default=0, help="the config's seed (default 0)")
    p.add_argument("-q", "--quiet", action="store_true", help="only warnings and errors")
    p.set_defaults(func=init_config_main)
    return parser


def main(argv=None) -> int:
    """Entry point of the ``vpdr`` script; returns the exit status (0 ok, 1 no image predicted, 2 bad inputs)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    root = logging.getLogger()
    handlers, level = root.handlers[:], root.level  # restored on return: main() may run in-process
    setup_logging(level=logging.WARNING if getattr(args, "quiet", False) else logging.INFO)
    try:
        return args.func(args)
    except UsageError as e:
        print(f"vpdr {args.command}: error: {e}", file=sys.stderr)
        return 2
    finally:
        root.handlers[:] = handlers
        root.setLevel(level)


if __name__ == "__main__":
    sys.exit(main())
