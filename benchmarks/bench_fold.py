"""Is a stage-1 network that does not fit its pairs folded front to back? (CSV)

Run from the repository root on a finished run (config/learn.yaml's DAG, any training stores)::

    python benchmarks/bench_fold.py --workdir RUN --checkpoint RUN/results/models/car/vpdr/stage1.pt
        --setting NAME [--stores auto|oracle|recon] [--frames 64] [--out benchmarks/results/fold.csv] [--append]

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
- ``videos_once``, ``videos_twice``, ``videos_none``: the share of videos whose answers go round
  once per turn of the camera, twice, or not at all (a fold, or one answer for every view): per
  video, the azimuths of the predicted and the true viewing directions (each about the normal of
  their own least-squares plane) and the winding d in {0, 1, 2} that best maps one onto the other
  (:func:`vpdr.train.monitor.winding`; stage 1 logs it for its training videos).

And how front / back symmetric the run's category is: ``half_turn_chamfer``, the median over its
single-image test instances of the symmetric Chamfer distance (mean nearest-neighbour distance both
ways, over the cloud's box diagonal) between an instance's ground-truth cloud and the same cloud
turned half a turn about the vertical through its box centre; ``mirror_chamfer``, the same for its
left / right mirror image, which the generator's bodies have exactly: the floor that point sampling
alone gives.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from _bench import cpu_name, other_settings, write_csv
from scipy.spatial import cKDTree

from vpdr.data import PairBatches
from vpdr.geometry import geodesic_angle
from vpdr.metrics.pose import relative_pose_errors
from vpdr.reconstruct.fuse import read_ply
from vpdr.train import TrainConfig
from vpdr.train.checkpoint import load_model
from vpdr.train.monitor import predict_store_poses, winding
from vpdr.train.stage1 import data_config

BINS = (0, 30, 60, 90, 120, 150, 180)


def video_fold(R: np.ndarray, R_hat: np.ndarray) -> dict:
    """One video's true (N, 3, 3) and predicted (N, 3, 3) world-to-camera rotations, in frame order ->
    ``true`` / ``pred`` relative angles (deg) of its pairs i < j, and the ``winding`` of its answers."""
    i, j = np.triu_indices(len(R), k=1)
    rel = lambda Q: Q[j] @ np.swapaxes(Q[i], -1, -2)  # noqa: E731  (R_j R_i^T)
    eye = np.broadcast_to(np.eye(3), (len(i), 3, 3))
    true = np.degrees(geodesic_angle(rel(R), eye))
    pred = np.degrees(geodesic_angle(rel(R_hat), eye))
    d, r = winding(R, R_hat)
    return {"true": true, "pred": pred, "winding": d, "concentration": r}


def chamfer(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric Chamfer distance of two (N, 3) clouds: the mean of both ways' mean NN distances."""
    return 0.5 * (cKDTree(b).query(a)[0].mean() + cKDTree(a).query(b)[0].mean())


def category_symmetry(instances: Path) -> dict:
    """``half_turn_chamfer`` / ``mirror_chamfer`` (fractions of the box diagonal; medians) over the
    ``<instance>/points.ply`` clouds (canonical frame: x forward, z up) under ``instances``."""
    half, mirror = [], []
    for f in sorted(instances.glob("*/points.ply")):
        P = read_ply(f)
        lo, hi = P.min(0), P.max(0)
        Q = P - (lo + hi) / 2
        size = float(np.linalg.norm(hi - lo))
        half.append(chamfer(Q, Q * [-1.0, -1.0, 1.0]) / size)
        mirror.append(chamfer(Q, Q * [1.0, -1.0, 1.0]) / size)
    if not half:
        return {"half_turn_chamfer": float("nan"), "mirror_chamfer": float("nan"), "n_instances": 0}
    return {"half_turn_chamfer": float(np.median(half)), "mirror_chamfer": float(np.median(mirror)),
            "n_instances": len(half)}


def own_videos(model, stores, clouds, views, frames: int = 64) -> dict:
    """A network on its training videos (eval mode, the centred views it was trained on), one
    prediction per frame: ``true`` / ``pred`` relative angles (deg) of every pair of each video,
    pooled; per video its ``winding`` and its median ``e_R_rel`` (deg, as stage 1 logs it)."""
    data = PairBatches(stores, views, seed=0, n_steps=1, clouds=clouds if views.object_crop else None)
    out = {"true": [], "pred": [], "winding": [], "e_R_rel": []}
    for k, s in enumerate(stores):
        inputs = (lambda f, k=k: data.frame_input(k, f)["image"]) if views.object_crop else None
        p = predict_store_poses(model, s, frames, inputs=inputs)
        v = video_fold(p["R"], p["R_hat"])
        out["true"].append(v["true"])
        out["pred"].append(v["pred"])
        out["winding"].append(v["winding"])
        out["e_R_rel"].append(float(np.median(relative_pose_errors(p["R"], p["T"], p["R_hat"], p["T_hat"])[0])))
    return {"true": np.concatenate(out["true"]), "pred": np.concatenate(out["pred"]),
            "winding": np.array(out["winding"]), "e_R_rel": np.array(out["e_R_rel"])}


def fold_figures(v: dict) -> dict:
    """The CSV's figures of :func:`own_videos`' output (see the module docstring)."""
    true, pred, wind = v["true"], v["pred"], v["winding"]
    row = {"n_videos": len(wind)}
    for a, b in zip(BINS[:-1], BINS[1:], strict=True):
        m = (true >= a) & ((true < b) if b < 180 else (true <= b))
        row[f"pred_rel_{a}_{b}"] = float(np.median(pred[m])) if m.any() else float("nan")
    row.update(videos_once=float(np.mean(wind == 1)), videos_twice=float(np.mean(wind == 2)),
               videos_none=float(np.mean(wind == 0)))
    return row


def stores_kind_of(names: list[str], res: Path, checkpoint: Path) -> str:
    """``oracle`` or ``recon``: the one kind of store under ``res/stores`` that holds every one of a
    checkpoint's training videos (its checkpoint names the videos, not the kind)."""
    kinds = [k for k in ("oracle", "recon") if all((res / "stores" / k / f"{n}.zarr").exists() for n in names)]
    if len(kinds) != 1:
        raise FileNotFoundError(f"{checkpoint}: {'both kinds of' if kinds else 'no'} training stores under "
                                f"{res / 'stores'} hold its {len(names)} videos; pass --stores oracle|recon "
                                "(and --workdir of the run that trained it)")
    return kinds[0]


def fold_row(checkpoint: Path, workdir: Path, stores_kind: str, frames: int) -> tuple[str, dict]:
    """(category, the CSV figures) of a checkpoint on its training stores under ``workdir``
    (``stores_kind``: ``oracle``, ``recon`` or ``auto``, see :func:`stores_kind_of`)."""
    model, ck = load_model(checkpoint)
    names = ck["sequences"]
    res = workdir / "results"
    if stores_kind == "auto":
        stores_kind = stores_kind_of(names, res, checkpoint)
    stores = [res / "stores" / stores_kind / f"{n}.zarr" for n in names]
    cloud_dir = res / ("oracle_clouds" if stores_kind == "oracle" else "clouds")
    clouds = [cloud_dir / f"{n}.ply" for n in names]
    missing = [str(s) for s in stores if not s.exists()]
    if missing:
        raise FileNotFoundError(f"{checkpoint}: its training stores are not under {res / 'stores' / stores_kind} "
                                f"({len(missing)} missing, e.g. {missing[0]}); pass --stores or --workdir of the run")
    trained = ck.get("input", {})
    views = data_config(model.config, TrainConfig(object_crop=bool(trained.get("object_crop", False)),
                                                  crop_margin=float(trained.get("crop_margin", 1.1))))
    row = fold_figures(own_videos(model, stores, clouds, views, frames))
    row.update(train_e_R_rel=float(np.median(list(ck["train_e_R_rel_deg"].values())))
               if ck.get("train_e_R_rel_deg") else float("nan"), seed=ck.get("seed"))
    return names[0].split("/", 1)[0], row


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workdir", type=Path, required=True)
    ap.add_argument("--checkpoint", type=Path, required=True)
    ap.add_argument("--setting", required=True)
    ap.add_argument("--stores", default="auto", choices=("auto", "oracle", "recon"),
                    help="the training stores' kind (default: the one kind that holds the checkpoint's videos)")
    ap.add_argument("--frames", type=int, default=64)
    ap.add_argument("--out", default="benchmarks/results/fold.csv")
    ap.add_argument("--append", action="store_true", help="replace only this --setting's row of --out")
    a = ap.parse_args(argv)
    torch.manual_seed(0)
    category, figures = fold_row(a.checkpoint, a.workdir, a.stores, a.frames)
    row = {"setting": a.setting, "category": category, **figures,
           **category_symmetry(a.workdir / "resources" / "synth" / category / "testset" / "instances"),
           "cpu": cpu_name()}
    print(row, flush=True)
    write_csv(a.out, (other_settings(a.out, a.setting) if a.append else []) + [row])


if __name__ == "__main__":
    main()
