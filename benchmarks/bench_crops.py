"""Object-centred training views (vpdr.data.crops) -> benchmarks/results/crops.csv.

On freshly generated synthetic sequences (oracle stores at the generator's resolution, their
clouds fused from the stores' depth with vpdr.reconstruct.fuse: no ground truth in the clouds),
two kinds of rows:

- ``kind=accuracy``: per category, median and minimum over frames of the IoU of the fused cloud's
  box (:func:`vpdr.data.crops.cloud_boxes`, clipped to the image) with the true mask's box, and of
  the reconstruction's object mask (:func:`vpdr.data.crops.object_mask`) with the true mask;
- ``kind=loading``: ms per batch of vpdr.data.PairBatches (``--batch`` pairs at ``--height x
  --width``) for whole frames, object crops, and object crops with background replacement, with
  the frame cache off (``cold``) and after every frame was cached once (``warm``), plus the cache's
  bytes per frame (``warm`` only).

Usage: ``python benchmarks/bench_crops.py [--sequences 2] [--frames 24] [--batches 20]``.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from _bench import write_csv  # benchmarks/ is on sys.path when run as a script

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

OUT = Path(__file__).resolve().parent / "results" / "crops.csv"


def make_data(root: Path, categories, n_seq: int, frames: int, seed: int):
    """Oracle stores and fused clouds: {category: [(store, cloud PLY), ...]}."""
    from vpdr.io import open_store
    from vpdr.reconstruct.fuse import fuse_pointcloud, write_ply
    from vpdr.synth import SynthConfig, generate_sequence, write_oracle_store

    cfg = SynthConfig(n_frames=(frames, frames))
    out = {}
    for cat in categories:
        for i in range(n_seq):
            name = f"seq{i:03d}"
            seq, gt = root / cat / "sequences" / name, root / cat / "ground_truth" / name
            generate_sequence(cat, i, seq, gt, cfg, seed=seed)
            store = write_oracle_store(seq, gt, root / "stores" / cat / f"{name}.zarr", category=cat, sequence=name,
                                       modality="rgb" if cat == "car" else "rgbd", seed=seed)
            st = open_store(store)
            points, _ = fuse_pointcloud(st["D"][...], st["D_conf"][...], st["K"][...], st["R"][...], st["T"][...])
            cloud = root / "clouds" / cat / f"{name}.ply"
            cloud.parent.mkdir(parents=True, exist_ok=True)
            write_ply(cloud, points)
            out.setdefault(cat, []).append((store, cloud))
    return out


def accuracy_rows(data) -> list[dict]:
    import numpy as np

    from vpdr.data.crops import ObjectCloud, box_iou, cloud_boxes, mask_box, object_mask
    from vpdr.io import open_store
    from vpdr.reconstruct.fuse import read_ply

    rows = []
    for cat, pairs in data.items():
        box_iou_all, mask_iou_all, ms = [], [], []
        for store, cloud in pairs:
            st = open_store(store)
            K, R, T, D, C, M = (st[k][...] for k in ("K", "R", "T", "D", "D_conf", "masks"))
            points = read_ply(cloud)
            b = cloud_boxes(points, K, R, T, M.shape[1:], clip=True)
            box_iou_all += list(box_iou(b, np.array([mask_box(m) for m in M])))
            obj = ObjectCloud.from_points(points)
            for f in range(len(M)):
                t0 = time.perf_counter()
                m = object_mask(D[f], C[f], K[f], R[f], T[f], obj)
                ms.append(1e3 * (time.perf_counter() - t0))
                mask_iou_all.append((m & M[f]).sum() / (m | M[f]).sum())
        rows.append({"kind": "accuracy", "category": cat, "frames": len(box_iou_all),
                     "box_iou_median": round(float(np.median(box_iou_all)), 3),
                     "box_iou_min": round(float(np.min(box_iou_all)), 3),
                     "mask_iou_median": round(float(np.median(mask_iou_all)), 3),
                     "mask_iou_min": round(float(np.min(mask_iou_all)), 3),
                     "mask_ms_per_frame": round(float(np.median(ms)), 2)})
    return rows


def loading_rows(data, height: int, width: int, batch: int, n_batches: int) -> list[dict]:
    import numpy as np

    from vpdr.data import DataConfig, PairBatches

    stores = [s for pairs in data.values() for s, _ in pairs]
    clouds = [c for pairs in data.values() for _, c in pairs]
    settings = {"whole_frame": {}, "object_crop": {"object_crop": True},
                "object_crop_background": {"object_crop": True, "background_other": 0.3,
                                           "background_texture": 0.3, "background_flat": 0.2}}
    rows = []
    for name, kw in settings.items():
        for cache in ("cold", "warm"):
            cfg = DataConfig(height, width, batch, cache_mb=0 if cache == "cold" else 1024, **kw)
            ds = PairBatches(stores, cfg, seed=0, n_steps=10**6, clouds=clouds)
            ds[0]  # opens the stores, reads the clouds
            if cache == "warm":
                for si, n in enumerate(ds.n_frames):
                    for f in range(n):
                        ds.frame_input(si, f)
            times = []
            for step in range(1, n_batches + 1):
                t0 = time.perf_counter()
                ds[step]
                times.append(time.perf_counter() - t0)
            rows.append({"kind": "loading", "setting": name, "cache": cache, "height": height, "width": width,
                         "pairs_per_batch": batch, "ms_per_batch": round(1e3 * float(np.median(times)), 2),
                         "cache_kb_per_frame": round(ds._cache_bytes / max(len(ds._cache), 1) / 1024, 1)
                         if cache == "warm" else ""})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--categories", nargs="+", default=["car", "chair"])
    ap.add_argument("--sequences", type=int, default=2, help="sequences per category")
    ap.add_argument("--frames", type=int, default=24,
                    help="frames per sequence (more where the generator's 5 deg step needs them)")
    ap.add_argument("--height", type=int, default=96)
    ap.add_argument("--width", type=int, default=128)
    ap.add_argument("--batch", type=int, default=8, help="pairs per batch")
    ap.add_argument("--batches", type=int, default=20, help="timed batches per setting")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=OUT)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        data = make_data(Path(tmp), a.categories, a.sequences, a.frames, a.seed)
        rows = accuracy_rows(data) + loading_rows(data, a.height, a.width, a.batch, a.batches)
    print(write_csv(a.out, rows))


if __name__ == "__main__":
    main()
