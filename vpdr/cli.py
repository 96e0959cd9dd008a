"""The ``vpdr`` console script.

``vpdr predict --checkpoint CKPT --out DIR IMAGE...``: single-image prediction with a trained
VpDR-Net (files described in :func:`vpdr.predict.write_prediction`). Errors (a missing or unreadable
image, a checkpoint that is not a VpDR-Net one or of another config than ``--config``) print one
line naming the file and exit with status 2; nothing is written then.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from pathlib import Path

# Before torch loads OpenMP: idle OpenMP threads sleep instead of spinning. On a shared machine
# (more runnable processes than cores) spinning threads made a 2-thread forward/backward 10x
# slower than a 1-thread one (measured: 5.3 s vs 0.48 s at load ~10 on 2 cores; 0.64 s passive).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np  # noqa: E402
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


def _read_images(paths) -> list[np.ndarray]:
    from vpdr.io.sequence import read_rgb

    images = []
    for p in paths:
        p = Path(p)
        if not p.exists():
            raise UsageError(f"{p}: image not found")
        if not p.is_file():
            raise UsageError(f"{p}: not a file")
        try:
            images.append(read_rgb(p))
        except ValueError as e:
            raise UsageError(f"{p}: unreadable image (not an image file, or truncated)") from e
    return images


def _intrinsics(args, images) -> np.ndarray | None:
    from vpdr.geometry import intrinsics_matrix
    from vpdr.io.sequence import read_intrinsics

    if args.intrinsics is not None:
        try:
            intr = read_intrinsics(args.intrinsics)
        except (FileNotFoundError, ValueError) as e:
            raise UsageError(str(e)) from e
        for p, im in zip(args.images, images, strict=True):
            if im.shape[:2] != (intr["height"], intr["width"]):
                raise UsageError(f"{p}: image is {im.shape[1]}x{im.shape[0]} but {args.intrinsics} is for "
                                 f"{intr['width']}x{intr['height']}")
        return np.stack([intr["K"]] * len(images))
    if args.focal is not None:
        f = args.focal
        return np.stack([intrinsics_matrix(f, f, (im.shape[1] - 1) / 2, (im.shape[0] - 1) / 2)
                         for im in images])
    return None


def predict_main(args) -> int:
    from vpdr.predict import predict_images, write_prediction
    from vpdr.train.checkpoint import load_model

    if args.out.exists() and not args.out.is_dir():
        raise UsageError(f"{args.out}: --out exists and is not a folder")
    expect = _model_config_from_yaml(args.config) if args.config else None
    try:
        model, ck = load_model(args.checkpoint, expect=expect)
    except FileNotFoundError as e:
        raise UsageError(f"{args.checkpoint}: checkpoint not found") from e
    except ValueError as e:  # CheckpointError names the file
        raise UsageError(str(e)) from e
    images = _read_images(args.images)
    stems = [Path(p).stem for p in args.images]
    dup = sorted({s for s in stems if stems.count(s) > 1})
    if dup:
        raise UsageError(f"two input images share the name stem(s) {dup}: their outputs would collide")
    K = _intrinsics(args, images)
    stage = ck.get("stage")
    clouds = stage == 2
    if not clouds:
        log.warning("%s: a stage-%s checkpoint (Phi_pcl not trained): no point clouds are written",
                    args.checkpoint, stage)
    K_default = np.asarray(ck["K_train"], np.float64) if "K_train" in ck else None
    if K is None:
        log.info("no intrinsics given: assuming the training cameras' (K_train) at the network resolution")
    views = ck.get("input", {"object_crop": False, "crop_margin": 1.1})
    boxes = None
    if args.box is not None:
        # given with (0, 0) the image's top-left corner; vpdr's pixel centres are at integers
        boxes = np.tile(np.asarray(args.box, np.float64) - 0.5, (len(images), 1))
    elif views["object_crop"]:
        log.warning("%s was trained on object crops: without --box the whole image is shown to it",
                    args.checkpoint)
    preds = predict_images(model, images, K, K_default=K_default, tau=args.tau, seed=args.seed,
                           completion=clouds, boxes=boxes, crop_margin=float(views["crop_margin"]))
    meta = {"checkpoint": str(args.checkpoint), "stage": stage, "units": _units(ck), "tau": args.tau}
    for path, stem, pred in zip(args.images, stems, preds, strict=True):
        files = write_prediction(pred, args.out, stem, fuse=args.fuse, clouds=clouds,
                                 meta={**meta, "image": str(path)})
        log.info("%s: wrote %s", path, ", ".join(f.name for f in files))
    return 0


def _units(ck) -> str:
    metric = ck.get("metric")
    if metric and all(metric):
        return "metres (trained on metric RGBD sequences)"
    return "network units (arbitrary, consistent across the category)"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="vpdr",
                                     description="VpDR-Net: learning 3D object categories from videos")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("predict", help="viewpoint, depth and point cloud from single images",
                       description="Predict, per image, the viewpoint (<stem>_viewpoint.json), depth and its "
                                   "confidence (<stem>_depth.png, <stem>_depth_sigma.png: uint16, 1000 x "
                                   "network units; <stem>_depth_vis.png) and the completed point cloud "
                                   "(<stem>_cloud.ply, camera frame), at the network's input resolution.")
    p.add_argument("--checkpoint", required=True, type=Path, help="trained VpDR-Net checkpoint (.pt)")
    p.add_argument("--out", required=True, type=Path, help="output folder (created)")
    p.add_argument("--config", type=Path, default=None,
                   help="config YAML whose model: section the checkpoint must match (refused otherwise)")
    p.add_argument("--intrinsics", type=Path, default=None,
                   help="intrinsics.json (width, height, fx, fy, cx, cy) of all the images")
    p.add_argument("--focal", type=float, default=None,
                   help="focal length in pixels of the images as given (principal point at the centre)")
    p.add_argument("--fuse", action="store_true",
                   help="also write <stem>_cloud_fused.ply: the completed cloud merged with the depth cloud")
    p.add_argument("--tau", type=float, default=0.5,
                   help="completed cloud: support points with mass >= tau / M (default 0.5)")
    p.add_argument("--seed", type=int, default=0, help="seed of the test-time leave-out sampling")
    p.add_argument("--box", type=float, nargs=4, default=None, metavar=("X0", "Y0", "X1", "Y1"),
                   help="the object's box in the image(s), (0, 0) = the image's top-left corner, (W, H) its "
                        "bottom-right: the network sees it enlarged and cut as its training views were "
                        "(default: the whole image)")
    p.add_argument("-q", "--quiet", action="store_true", help="only warnings and errors")
    p.add_argument("images", nargs="+", type=Path, metavar="IMAGE", help="input images (PNG, JPEG, ...)")
    p.set_defaults(func=predict_main)
    return parser


def main(argv=None) -> int:
    """Entry point of the ``vpdr`` script; returns the exit status (0 ok, 2 bad inputs)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "intrinsics", None) is not None and getattr(args, "focal", None) is not None:
        parser.error("give --intrinsics or --focal, not both")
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
