"""Cost of the ImageNet trunk: one VpDR-Net training step, ResNet variant vs EfficientNet-Lite0 (CSV).

Usage (from the repository root)::

    nice python benchmarks/bench_trunk.py [--threads 2] [--steps 10] [--pairs 8]
        [--sizes 60x80 96x128] [--out benchmarks/results/trunk.csv]

For each input size and trunk, the network is config.yaml's ``model`` section (the toy heads) with
``trunk`` set to ``resnet_variant`` (the toy ResNet variant) or ``efficientnet_lite0`` (ImageNet
weights). One step is :func:`vpdr.train.stage1.stage1_step` without augmentation (forward of all
2 x pairs images, viewpoint and depth losses) + backward + the optimizer step, on random images and
poses (the cost does not depend on the content). The four settings run in turn within each repeat,
so the machine's load drifts over all of them alike; the median over ``--steps`` repeats after one
warm-up is reported, in wall and CPU seconds. Rows: ``height, width, trunk, threads, pairs,
trunk_params, params, wall_s, cpu_s, images_per_s, ratio_to_resnet`` (wall-time ratio at the same
size), ``load_avg`` (1-minute load average at the start).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # no spinning threads on a shared machine

import numpy as np  # noqa: E402
import torch  # noqa: E402
import yaml  # noqa: E402
from _bench import write_csv  # noqa: E402  (benchmarks/ is on sys.path when run as a script)

from vpdr.augment import AugmentConfig  # noqa: E402
from vpdr.config import from_dict  # noqa: E402
from vpdr.geometry import random_rotation  # noqa: E402
from vpdr.losses import ScaleTracker  # noqa: E402
from vpdr.models import ModelConfig, VpDRNet, count_parameters  # noqa: E402
from vpdr.train import TrainConfig  # noqa: E402
from vpdr.train.loop import make_optimizer  # noqa: E402
from vpdr.train.stage1 import stage1_step  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
TRUNKS = ("resnet_variant", "efficientnet_lite0")


def random_batch(pairs: int, height: int, width: int, seed: int) -> dict:
    """A :class:`vpdr.data.PairBatches`-shaped batch of random images, poses and depths."""
    g = torch.Generator().manual_seed(seed)
    R = torch.from_numpy(random_rotation(np.random.default_rng(seed), 2 * pairs)).float()
    return {"image": torch.rand(pairs, 2, 3, height, width, generator=g),
            "R": R.view(pairs, 2, 3, 3), "T": torch.randn(pairs, 2, 3, generator=g),
            "depth": 1 + torch.rand(pairs, 2, height, width, generator=g),
            "conf": torch.ones(pairs, 2, height, width), "metric": torch.zeros(pairs, dtype=torch.bool)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=10, help="timed repeats per setting (median reported)")
    ap.add_argument("--pairs", type=int, default=8, help="pairs per batch (2 x pairs images)")
    ap.add_argument("--sizes", nargs="+", default=["60x80", "96x128"], help="HxW input sizes")
    ap.add_argument("--out", type=Path, default=REPO / "benchmarks" / "results" / "trunk.csv")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    base = yaml.safe_load((REPO / "config.yaml").read_text()).get("model", {})
    cfg = TrainConfig(batch_size=a.pairs, augment_warmup=0)
    aug = AugmentConfig(enabled=False)
    settings = []
    for size in a.sizes:
        h, w = (int(v) for v in size.split("x"))
        for trunk in TRUNKS:
            mc = from_dict(ModelConfig, {**base, "height": h, "width": w, "trunk": trunk}, "model")
            torch.manual_seed(0)
            model = VpDRNet(mc).train()
            params = [p for n, p in model.named_parameters() if not n.startswith("pcl.")]
            settings.append({"h": h, "w": w, "trunk": trunk, "model": model,
                             "opt": make_optimizer(params, cfg), "batch": random_batch(a.pairs, h, w, 0),
                             "walls": [], "cpus": []})
    load = os.getloadavg()[0]
    names = [f"seq{i}" for i in range(a.pairs)]
    for rep in range(a.steps + 1):  # repeat 0 is the warm-up
        for s in settings:
            wall, cpu = time.perf_counter(), time.process_time()
            loss, _ = stage1_step(s["model"], s["batch"], names, ScaleTracker(), cfg, aug, 0, rep)
            s["opt"].zero_grad()
            loss.backward()
            s["opt"].step()
            if rep:
                s["walls"].append(time.perf_counter() - wall)
                s["cpus"].append(time.process_time() - cpu)
    rows, ref = [], {}
    for s in settings:
        wall, cpu = float(np.median(s["walls"])), float(np.median(s["cpus"]))
        if s["trunk"] == "resnet_variant":
            ref[(s["h"], s["w"])] = wall
        rows.append({"height": s["h"], "width": s["w"], "trunk": s["trunk"], "threads": a.threads,
                     "pairs": a.pairs, "trunk_params": count_parameters(s["model"].trunk),
                     "params": count_parameters(s["model"]), "wall_s": round(wall, 4), "cpu_s": round(cpu, 4),
                     "images_per_s": round(2 * a.pairs / wall, 1),
                     "ratio_to_resnet": round(wall / ref[(s["h"], s["w"])], 2), "load_avg": round(load, 1)})
        print(rows[-1], flush=True)
    print(f"wrote {write_csv(a.out, rows)}")


if __name__ == "__main__":
    main()
