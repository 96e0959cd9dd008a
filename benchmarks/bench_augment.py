"""Benchmark of the geometry-aware augmentation (vpdr.augment): speed and warp quality.

Run from the repository root (prefix with ``nice`` on a shared machine)::

    python benchmarks/bench_augment.py [--out benchmarks/results/augment.csv] [--device cpu|cuda]
        [--threads N] [--repeats 5] [--no-quality] [--no-paper-model]

Rows (one CSV, ``section`` column):

- ``speed``: augmented samples per second of :func:`vpdr.augment.augment_batch` (every sample
  augmented: ``probability = 1``) at the toy (60x80, batch 16) and paper (240x320, batch 8)
  resolutions, per warp variant, and the ratio of the augmentation time to one training step
  (forward + backward + Adam) of ``VpDRNet`` on the same batch (``ModelConfig()`` at 60x80,
  ``ModelConfig.paper()`` at 240x320), or of a plain 4-layer conv net when ``vpdr.models`` is
  not importable (the ``train_model`` column says which).
- ``quality``: warping frames of a synthetic car sequence (default textures, 240x320, ~5 degrees
  between frames) to their neighbours, against the neighbour's render: PSNR on non-hole object
  pixels, object and image hole fractions, median depth abs-rel, filled cracks per image, for
  each warp variant and for the GT depth vs the noisy sensor depth (with holes) of the sequence.
- ``holes``: mean hole fraction of random perturbations (default ranges) with and without the
  forward bias.

The 1-minute load average is recorded per row: CPU timings on a shared machine are only
comparable at similar load.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from _bench import write_csv  # benchmarks/ is on sys.path when run as a script

from vpdr.augment import AugmentConfig, augment_batch, sample_perturbation, scene_centre_depth, warp
from vpdr.data.pairs import frame_to_input
from vpdr.geometry import relative_pose
from vpdr.io import sequence as seqio
from vpdr.synth import SynthConfig, generate_sequence

VARIANTS = {  # name: AugmentConfig overrides
    "default": {},
    "colour_splat": {"colour": "splat"},
    "hard_zbuffer": {"blend_tolerance": 0.0},
    "no_crack_fill": {"fill_cracks": False},
    "min_weight_0": {"min_weight": 0.0},
    "min_weight_0.2": {"min_weight": 0.2},
    "nearest": {"splat": "nearest"},
    "nearest_no_fill": {"splat": "nearest", "fill_cracks": False},
    "nearest_fill4": {"splat": "nearest", "crack_min_neighbours": 4},
}
SPEED_VARIANTS = ("default", "colour_splat", "nearest")
QUALITY_METRICS = ("psnr_db", "object_hole_frac", "hole_frac", "depth_absrel_median", "cracks")
RESOLUTIONS = {"toy": (60, 80, 16), "paper": (240, 320, 8)}


def load_1min() -> float:
    return round(os.getloadavg()[0], 2)


def make_sequence(root: Path, n_frames: int = 4):
    """A synthetic car sequence (default textures, 240x320): images, GT and sensor depth, poses."""
    cfg = SynthConfig(n_frames=(n_frames, n_frames), arc_deg=(5.0 * (n_frames - 1),) * 2, rgb_noise_std=0.0,
                      gt_points=100)
    generate_sequence("car", 0, root / "seq", root / "gt", cfg, seed=0)
    cams = seqio.read_cameras(root / "gt" / seqio.CAMERAS)
    gt = seqio.read_gt_frames(root / "gt" / seqio.FRAMES)
    rgb = [seqio.read_rgb(p) for p in seqio.list_frames(root / "seq" / seqio.RGB_DIR)]
    sensor = [seqio.read_depth_png(p) for p in seqio.list_frames(root / "seq" / seqio.DEPTH_DIR)]
    return {"rgb": rgb, "image": torch.from_numpy(np.stack(rgb)).permute(0, 3, 1, 2).float() / 255.0,
            "depth": torch.from_numpy(gt["depth"]),
            "sensor": torch.from_numpy(np.stack(sensor).astype(np.float32)),
            "mask": torch.from_numpy(gt["mask"]), **{k: torch.from_numpy(cams[k]) for k in ("K", "R", "T")}}


def sync(device):
    if device.type == "cuda":
        torch.cuda.synchronize()


def timeit(fn, device, repeats: int) -> float:
    """Median seconds of ``fn()`` over ``repeats`` runs after one warm-up."""
    fn()
    sync(device)
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        sync(device)
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def make_batch(seq, H, W, B, device):
    """B samples (frames of the sequence round-robin) resized to H x W like the training data."""
    items = []
    for i in range(B):
        f = i % len(seq["rgb"])
        x = frame_to_input(seq["rgb"][f], seq["K"][f].numpy(), H, W, depth=seq["depth"][f].numpy())
        items.append({**x, "R": seq["R"][f].float(), "T": seq["T"][f].float()})
    return {k: torch.stack([it[k] for it in items]).to(device) for k in items[0]}


def train_step_fn(H, W, B, device, paper: bool):
    """A closure running one forward + backward + Adam step, and the model's name."""
    try:
        from vpdr.models import ModelConfig, VpDRNet

        model = VpDRNet(ModelConfig.paper() if paper else ModelConfig()).to(device)
        name = "VpDRNet(ModelConfig.paper())" if paper else "VpDRNet(ModelConfig())"
    except ImportError:
        nn = torch.nn
        model = nn.Sequential(
            nn.Conv2d(3, 32, 3, 2, 1), nn.ReLU(), nn.Conv2d(32, 64, 3, 2, 1), nn.ReLU(),
            nn.Conv2d(64, 128, 3, 2, 1), nn.ReLU(), nn.Conv2d(128, 9, 3, 1, 1)).to(device)
        name = "plain 4-layer conv net (vpdr.models not importable)"
    opt = torch.optim.Adam(model.parameters(), 1e-4)
    x = torch.rand(B, 3, H, W, device=device)

    def step():
        out = model(x)
        outs = out.values() if isinstance(out, dict) else [out]
        loss = sum(v.float().mean() for v in outs if torch.is_tensor(v) and v.is_floating_point())
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    return step, name


def speed_rows(seq, device, repeats, paper_model, common):
    rows = []
    for res, (H, W, B) in RESOLUTIONS.items():
        batch = make_batch(seq, H, W, B, device)
        step = None
        if res == "toy" or paper_model:
            step, model_name = train_step_fn(H, W, B, device, paper=(res == "paper"))
            t_step = timeit(step, device, max(2, repeats // 2) if res == "paper" else repeats)
        for variant in SPEED_VARIANTS:
            cfg = AugmentConfig(probability=1.0, **VARIANTS[variant])
            gen = torch.Generator().manual_seed(0)
            t_aug = timeit(lambda b=batch, c=cfg, g=gen: augment_batch(b, c, g), device, repeats)
            row = {"section": "speed", "resolution": res, "height": H, "width": W, "batch": B,
                   "variant": variant, "seconds_per_batch": round(t_aug, 5),
                   "samples_per_s": round(B / t_aug, 1), **common, "load_1min": load_1min()}
            if step is not None:
                row.update(train_model=model_name, train_step_s=round(t_step, 5),
                           aug_over_train_step=round(t_aug / t_step, 4))
            rows.append(row)
        del batch, step
    return rows


def psnr(x, y, m) -> float:
    return float(-10 * torch.log10(((x - y) ** 2).mean(0)[m].mean()))


def quality_rows(seq, common):
    rows = []
    n = len(seq["rgb"])
    pairs = [(i, i + 1) for i in range(n - 1)] + [(i + 1, i) for i in range(n - 1)]
    for depth_source in ("gt", "sensor"):
        for variant, over in VARIANTS.items():
            if depth_source == "sensor" and variant not in ("default", "nearest"):
                continue
            cfg = AugmentConfig(**over)
            acc = {k: [] for k in QUALITY_METRICS}
            for a, b in pairs:
                dR, dT = relative_pose(seq["R"][a], seq["T"][a], seq["R"][b], seq["T"][b])
                D = seq["depth" if depth_source == "gt" else "sensor"][a:a + 1]
                out = warp(seq["image"][a:a + 1], D, seq["K"][a:a + 1].float(), dR[None].float(),
                           dT[None].float(), cfg=cfg)
                mask = seq["mask"][b]
                m = mask & ~out["hole"][0]
                acc["psnr_db"].append(psnr(out["image"][0], seq["image"][b], m))
                acc["object_hole_frac"].append(float((mask & out["hole"][0]).sum() / mask.sum()))
                acc["hole_frac"].append(float(out["hole"].float().mean()))
                rel = ((out["depth"][0] - seq["depth"][b]).abs() / seq["depth"][b])[m]
                acc["depth_absrel_median"].append(float(rel.median()))
                acc["cracks"].append(float(out["crack"].sum()))
            rows.append({"section": "quality", "resolution": "240x320", "height": 240, "width": 320,
                         "batch": 1, "variant": variant, "depth_source": depth_source, "n_pairs": len(pairs),
                         **{k: float(f"{np.mean(v):.4g}") for k, v in acc.items()}, **common,
                         "load_1min": load_1min()})
    return rows


def hole_rows(seq, common, n=32):
    rows = []
    img, D = seq["image"][:1].expand(n, -1, -1, -1), seq["depth"][:1].expand(n, -1, -1)
    K = seq["K"][:1].float()
    for name, fb in (("forward_bias_default", AugmentConfig().forward_bias), ("forward_bias_0", 0.0)):
        cfg = AugmentConfig(forward_bias=fb)
        dR, dT = sample_perturbation(n, scene_centre_depth(D), cfg, torch.Generator().manual_seed(0))
        out = warp(img, D, K.expand(n, 3, 3), dR, dT, cfg=cfg)
        h = out["hole"].float().mean(dim=(1, 2))
        rows.append({"section": "holes", "resolution": "240x320", "height": 240, "width": 320, "batch": n,
                     "variant": name, "forward_bias": fb, "hole_frac": round(float(h.mean()), 5),
                     "hole_frac_p90": round(float(h.quantile(0.9)), 5), **common, "load_1min": load_1min()})
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="benchmarks/results/augment.csv")
    ap.add_argument("--device", default="cpu", help="cpu, cuda, or auto (cuda when available)")
    ap.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-quality", action="store_true", help="skip the quality and hole rows")
    ap.add_argument("--no-paper-model", action="store_true", help="skip the paper-size training step")
    args = ap.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    dev = torch.device("cuda" if args.device == "auto" and torch.cuda.is_available() else
                       ("cpu" if args.device == "auto" else args.device))
    common = {"device": str(dev) if dev.type == "cpu" else torch.cuda.get_device_name(dev),
              "threads": torch.get_num_threads(), "cpu_count": os.cpu_count(), "machine": platform.machine(),
              "torch": torch.__version__}
    with tempfile.TemporaryDirectory() as tmp:
        seq = make_sequence(Path(tmp))
    rows = speed_rows(seq, dev, args.repeats, not args.no_paper_model, common)
    if not args.no_quality:
        rows += quality_rows(seq, common) + hole_rows(seq, common)
    write_csv(args.out, rows)


if __name__ == "__main__":
    main()
