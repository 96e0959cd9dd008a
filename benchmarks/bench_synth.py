"""Benchmark of the procedural generator: seconds per frame and per sequence (and per test image).

Run from the repository root (prefix with ``nice`` on a shared machine)::

    python benchmarks/bench_synth.py [--out benchmarks/results/synth.csv] [--repeats 1]

Writes one CSV row per (category, task, settings): render-only time per frame (ray casting,
texturing, shading, sensor model), the whole ``generate_sequence`` (PNG/video/GT writing
included) per frame and per sequence, and ``generate_testset`` per image. The 1-minute load
average at the start of each row is recorded: timings on a shared machine are only comparable
at similar load.
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from vpdr.synth import SynthConfig, generate_sequence, generate_testset
from vpdr.synth.generate import intrinsics_from_fov, make_instance_for, make_rng
from vpdr.synth.path import walkaround
from vpdr.synth.scene import build_scene
from vpdr.synth.sensor import sensor_depth

SETTINGS = {  # name: SynthConfig overrides
    "default": {},
    "no_shadows": {"shadows": False},
    "480x640": {"height": 480, "width": 640},
}


def render_only(category: str, cfg: SynthConfig, n: int = 10) -> tuple[float, float]:
    """(wall, CPU) seconds per frame for render + sensor model, mean over ``n`` frames of one path."""
    inst = make_instance_for(category, "train", 0, 0)
    path = walkaround(make_rng(0, category, "train", 0, "path"), cfg, inst.centre, inst.size)
    sc = build_scene(
        inst,
        cfg,
        make_rng(0, category, "train", 0, "scene"),
        path["radius_mean"],
        float(path["eye"][:, 2].max()),
    )
    K = intrinsics_from_fov(cfg.width, cfg.height, cfg.fov_deg)
    rng = np.random.default_rng(0)
    t, c = time.perf_counter(), time.process_time()
    for i in range(n):
        out = sc.render(K, path["R"][i], path["T"][i], cfg.height, cfg.width, rng, cfg.rgb_noise_std)
        sensor_depth(out["depth"], out["cos_incidence"], rng, cfg)
    return (time.perf_counter() - t) / n, (time.process_time() - c) / n


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="benchmarks/results/synth.csv")
    ap.add_argument("--test-images", type=int, default=8)
    ap.add_argument("--settings", nargs="*", default=list(SETTINGS), choices=list(SETTINGS))
    args = ap.parse_args(argv)
    rows = []
    common = {"cpu_count": os.cpu_count(), "machine": platform.machine(), "python": platform.python_version()}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name in args.settings:
            cfg = SynthConfig(**SETTINGS[name])
            base = {
                "settings": name,
                "height": cfg.height,
                "width": cfg.width,
                "shadows": cfg.shadows,
                "n_clutter": cfg.n_clutter,
                "backdrop": cfg.backdrop,
                **common,
            }
            for cat in ("car", "chair"):
                load = os.getloadavg()[0]
                spf, cpf = render_only(cat, cfg)
                rows.append(
                    {
                        **base,
                        "category": cat,
                        "task": "render+sensor",
                        "n_frames": 10,
                        "seconds_total": 10 * spf,
                        "seconds_per_frame": spf,
                        "cpu_seconds_per_frame": cpf,
                        "load_1min": load,
                    }
                )
                if name == "480x640":
                    continue  # the render time is what changes with resolution
                load = os.getloadavg()[0]
                t, c = time.perf_counter(), time.process_time()
                meta = generate_sequence(cat, 0, tmp / f"{name}_{cat}", tmp / f"{name}_{cat}_gt", cfg, seed=0)
                dt, dc = time.perf_counter() - t, time.process_time() - c
                n = meta["n_frames"]
                rows.append(
                    {
                        **base,
                        "category": cat,
                        "task": "generate_sequence",
                        "n_frames": n,
                        "seconds_total": dt,
                        "seconds_per_frame": dt / n,
                        "cpu_seconds_per_frame": dc / n,
                        "load_1min": load,
                    }
                )
                if name == "default" and args.test_images > 0:
                    load = os.getloadavg()[0]
                    t, c = time.perf_counter(), time.process_time()
                    generate_testset(cat, tmp / f"ts_{cat}", cfg, seed=0, n_images=args.test_images)
                    dt, dc = time.perf_counter() - t, time.process_time() - c
                    n = args.test_images
                    rows.append(
                        {
                            **base,
                            "category": cat,
                            "task": "generate_testset",
                            "n_frames": n,
                            "seconds_total": dt,
                            "seconds_per_frame": dt / n,
                            "cpu_seconds_per_frame": dc / n,
                            "load_1min": load,
                        }
                    )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: f"{v:.4f}" if isinstance(v, float) else v for k, v in r.items()})


if __name__ == "__main__":
    main()
