"""Is a stage-1 network that does not fit its pairs folded front to back? (CSV)

Run from the repository root on a finished run (config/learn.yaml's DAG, any training stores)::

    python benchmarks/bench_fold.py --workdir RUN --checkpoint RUN/results/models/car/vpdr/stage1.pt
        --setting NAME [--stores oracle|recon] [--frames 64] [--out benchmarks/results/fold.csv] [--append]

Stage 1 asks only that the two answers of a pair differ by the pair's relative rotation. A car seen
from azimuth theta and from theta + 180 deg looks nearly the same (the generator's bodies are front /
back symmetric to 0.9% of their size, README "Farther views of the training objects"), so a network
that has not yet found what tells the front from the back gives those two views alike. Round a
walk-around its answers then either turn back on themselves (a fold: the viewing directions sweep
out and return) or go round twice while the camera goes round once (each half of the walk-around
answered as the whole). Both fit near pairs and fail pairs half a turn apart, and neither can be
left by small steps: the answers must tear apart where the two halves meet.

Per checkpoint, over every pair of up to ``--frames`` evenly spaced frames of each training video
(eval mode, the centred views it was trained on):

- ``pred_rel_<a>_<b>``: the median predicted relative angle of the pairs whose true relative angle is
  in [a, b) deg. A network that fits follows the truth; a folded one turns down in the last bin;
- ``sweep_ratio_median``: per video, how far the predicted viewing directions turn about their own
  axis (the normal of their least-squares plane) over the walk-around, over how far the true ones
  turn (1: once round with the camera; ~0: a fold; ~2: twice round); ``videos_single``,
  ``videos_folded``, ``videos_double``: the share of videos with that ratio in [0.6, 1.4], below 0.6
  and above 1.4.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from _bench import cpu_name, other_settings, write_csv

from vpdr.data import PairBatches
from vpdr.geometry import geodesic_angle
from vpdr.train import TrainConfig
from vpdr.train.checkpoint import load_model
from vpdr.train.monitor import predict_store_poses
from vpdr.train.stage1 import data_config

BINS = (0, 30, 60, 90, 120, 150, 180)
SINGLE = (0.6, 1.4)


def sweep(axes: np.ndarray) -> float:
    """Signed turn (radians) of (N, 3) unit viewing directions, in frame order, about the normal of
    their least-squares plane (the axis a walk-around turns about; its sign is arbitrary)."""
    c = axes - axes.mean(0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    az = np.unwrap(np.arctan2(c @ vt[1], c @ vt[0]))
    return float(az[-1] - az[0])


def video_fold(R: np.ndarray, R_hat: np.ndarray) -> dict:
    """One video's true (N, 3, 3) and predicted (N, 3, 3) world-to-camera rotations, in frame order ->
    ``true`` / ``pred`` relative angles (deg) of its pairs i < j, and the sweep ratio."""
    i, j = np.triu_indices(len(R), k=1)
    rel = lambda Q: Q[j] @ np.swapaxes(Q[i], -1, -2)  # noqa: E731  (R_j R_i^T)
    eye = np.broadcast_to(np.eye(3), (len(i), 3, 3))
    true = np.degrees(geodesic_angle(rel(R), eye))
    pred = np.degrees(geodesic_angle(rel(R_hat), eye))
    # a camera's viewing direction in the world (or the network's object frame) is R^T e_z = R[2]
    ratio = abs(sweep(R_hat[:, 2])) / max(abs(sweep(R[:, 2])), 1e-9)
    return {"true": true, "pred": pred, "ratio": ratio}


def fold_row(checkpoint: Path, workdir: Path, stores_kind: str, frames: int) -> dict:
    model, ck = load_model(checkpoint)
    names = ck["sequences"]
    res = workdir / "results"
    stores = [res / "stores" / stores_kind / f"{n}.zarr" for n in names]
    cloud_dir = res / ("oracle_clouds" if stores_kind == "oracle" else "clouds")
    clouds = [cloud_dir / f"{n}.ply" for n in names]
    missing = [str(s) for s in stores if not s.exists()]
    if missing:
        raise FileNotFoundError(f"{checkpoint}: its training stores are not under {res / 'stores' / stores_kind} "
                                f"({len(missing)} missing, e.g. {missing[0]}); pass --stores or --workdir of the run")
    views = ck.get("input", {})
    data = PairBatches(stores, data_config(model.config, TrainConfig(
        object_crop=bool(views.get("object_crop", False)), crop_margin=float(views.get("crop_margin", 1.1)))),
        seed=0, n_steps=1, clouds=clouds if views.get("object_crop") else None)
    true, pred, ratios = [], [], []
    for k, s in enumerate(stores):
        inputs = (lambda f, k=k: data.frame_input(k, f)["image"]) if views.get("object_crop") else None
        p = predict_store_poses(model, s, frames, inputs=inputs)
        v = video_fold(p["R"], p["R_hat"])
        true.append(v["true"])
        pred.append(v["pred"])
        ratios.append(v["ratio"])
    true, pred, ratios = np.concatenate(true), np.concatenate(pred), np.array(ratios)
    row = {"n_videos": len(stores)}
    for a, b in zip(BINS[:-1], BINS[1:], strict=True):
        m = (true >= a) & ((true < b) if b < 180 else (true <= b))
        row[f"pred_rel_{a}_{b}"] = float(np.median(pred[m])) if m.any() else float("nan")
    row.update(sweep_ratio_median=float(np.median(ratios)),
               videos_single=float(np.mean((ratios >= SINGLE[0]) & (ratios <= SINGLE[1]))),
               videos_folded=float(np.mean(ratios < SINGLE[0])), videos_double=float(np.mean(ratios > SINGLE[1])),
               train_e_R_rel=float(np.median(list(ck["train_e_R_rel_deg"].values())))
               if ck.get("train_e_R_rel_deg") else float("nan"), seed=ck.get("seed"))
    return row


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workdir", type=Path, required=True)
    ap.add_argument("--checkpoint", type=Path, required=True)
    ap.add_argument("--setting", required=True)
    ap.add_argument("--stores", default="oracle", choices=("oracle", "recon"))
    ap.add_argument("--frames", type=int, default=64)
    ap.add_argument("--out", default="benchmarks/results/fold.csv")
    ap.add_argument("--append", action="store_true", help="replace only this --setting's row of --out")
    a = ap.parse_args(argv)
    torch.manual_seed(0)
    row = {"setting": a.setting, **fold_row(a.checkpoint, a.workdir, a.stores, a.frames), "cpu": cpu_name()}
    print(row, flush=True)
    write_csv(a.out, (other_settings(a.out, a.setting) if a.append else []) + [row])


if __name__ == "__main__":
    main()
