"""Does the learned category tell the viewpoint of a new image? One row per category and method (CSV).

Run from the repository root on the working directory of a finished synthetic DAG run (it needs
the generator's single-image test set, held-out sequences and object masks)::

    python benchmarks/bench_generalization.py --workdir RUN --setting NAME
        [--categories car chair] [--out benchmarks/results/generalization.csv] [--append]

For ``vpdr`` (``results/models/<c>/vpdr/stage2.pt``, else ``stage1.pt``), ``vpnet_aligned`` and
``vpnet_supervised``, on single images of unseen instances in unseen scenes (T_G fitted on the
first half, errors on the rest, as in the posest table) and on the held-out sequences (the
generator's sequences the checkpoint did not train on; cut to the object the way the checkpoint's
training views were):

- ``single_image_e_R``, ``heldout_e_R``: median absolute rotation error (deg);
- ``cross_sequence_e_R_rel``: median relative rotation error over pairs of held-out frames from
  *different* sequences (no T_G involved: does the network put two scenes in one frame?);
- ``object_removed_e_R``: single images with the object's box filled by a flat colour (the
  answer should then be at chance, ~ 90-120 deg: it must come from the object);
- ``flip_rate``: share of single images more than 150 deg off (front/back confusions).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np
from _bench import other_settings, write_csv  # benchmarks/ is on sys.path when run as a script

from vpdr.evaluate.diagnose import edited_images
from vpdr.evaluate.predictions import vpdr_outputs, vpnet_outputs
from vpdr.evaluate.run import absolute_errors, checkpoint_views, load_vpdr, load_vpnet
from vpdr.evaluate.testsets import as_training_views, load_heldout_sequences, load_single_image
from vpdr.metrics.pose import relative_pose_errors
from vpdr.train import load_checkpoint

METHODS = ("vpdr", "vpnet_aligned", "vpnet_supervised")
FLIP_DEG = 150.0
COLUMNS = ["category", "method", "setting", "single_image_e_R", "heldout_e_R", "cross_sequence_e_R_rel",
           "object_removed_e_R", "flip_rate", "training_stores", "n_train_sequences", "n_single_images",
           "n_heldout_frames"]


def checkpoint_path(workdir: Path, category: str, method: str) -> Path:
    d = workdir / "results" / "models" / category / method
    if method == "vpdr":
        return d / "stage2.pt" if (d / "stage2.pt").exists() else d / "stage1.pt"
    return d / "model.pt"


def predict(method: str, model, images: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Predicted world-to-camera R (N, 3, 3), T (N, 3) (network units) for test images (N, H, W, 3)."""
    p = vpdr_outputs(model, images, K, with_clouds=False) if method == "vpdr" else vpnet_outputs(model, images, K)
    return p["R"].astype(np.float64), p["T"].astype(np.float64)


def cross_sequence_pairs(group: np.ndarray, max_pairs: int, rng: np.random.Generator) -> np.ndarray:
    """(P, 2) index pairs i < j whose frames come from different sequences (a seeded subset)."""
    i, j = np.triu_indices(len(group), k=1)
    keep = group[i] != group[j]
    i, j = i[keep], j[keep]
    if len(i) > max_pairs:
        sel = rng.choice(len(i), max_pairs, replace=False)
        i, j = i[sel], j[sel]
    return np.stack([i, j], 1)


def category_rows(workdir: Path, category: str, setting: str, frames: int, seed: int,
                  n_train: int | None = None, metric: bool | None = None) -> list[dict]:
    synth = workdir / "resources" / "synth" / category
    single = load_single_image(synth / "testset")
    ckpts = {m: checkpoint_path(workdir, category, m) for m in METHODS}
    ckpts = {m: p for m, p in ckpts.items() if p.exists()}
    if not ckpts:
        raise ValueError(f"{workdir}/results/models/{category}: no checkpoint of {METHODS} (run the DAG first)")
    names = sorted(p.name for p in (synth / "sequences").iterdir())
    if "vpdr" in ckpts:  # VpDR-Net checkpoints name their training sequences; VPNet's do not
        ck = load_checkpoint(ckpts["vpdr"])
        trained = {s.split("/", 1)[1] for s in ck["sequences"]}
        metric = bool(all(ck["metric"]))
    elif n_train is None or metric is None:
        raise ValueError(f"{category}: without a VpDR-Net checkpoint give --n-train and --metric")
    else:
        trained = set(names[:n_train])  # the DAG trains on the first sequences (common.smk)
    held_dirs = [synth / "sequences" / n for n in names if n not in trained]
    if len(held_dirs) < 2:
        raise ValueError(f"{synth}/sequences: {len(held_dirs)} held-out sequence(s); cross-sequence pairs need 2")
    held = load_heldout_sequences(held_dirs, [synth / "ground_truth" / p.name for p in held_dirs], frames, seed)
    views = checkpoint_views(ckpts)
    kinds = sorted(p.name for p in (workdir / "results" / "stores").iterdir() if (p / category).is_dir())
    stores = "+".join(kinds)  # oracle (the generator's cameras in a random gauge) or recon
    rows = []
    for method, path in ckpts.items():
        model = load_vpdr(path) if method == "vpdr" else load_vpnet(path)
        c = model.config
        ts_held = as_training_views(held, views, c.height, c.width)
        R, T = predict(method, model, single.images, single.K)
        e_single = absolute_errors(single, R, T, metric)[0]
        Rh, Th = predict(method, model, ts_held.images, ts_held.K)
        e_held = absolute_errors(ts_held, Rh, Th, metric)[0]
        t = ts_held.test
        pairs = cross_sequence_pairs(ts_held.group[t], 20_000, np.random.default_rng(seed))
        e_rel = relative_pose_errors(ts_held.R[t], ts_held.T[t], Rh[t], Th[t], pairs=pairs)[0]
        imgs, K = edited_images(single, "object box removed")
        Rr, Tr = predict(method, model, imgs, K)
        e_removed = absolute_errors(dataclasses.replace(single, images=imgs, K=K), Rr, Tr, metric)[0]
        rows.append({
            "category": category, "method": method, "setting": setting,
            "single_image_e_R": float(np.median(e_single)), "heldout_e_R": float(np.median(e_held)),
            "cross_sequence_e_R_rel": float(np.median(e_rel)), "object_removed_e_R": float(np.median(e_removed)),
            "flip_rate": float(np.mean(e_single > FLIP_DEG)), "training_stores": stores,
            "n_train_sequences": len(trained), "n_single_images": int(single.test.sum()),
            "n_heldout_frames": int(t.sum()),
        })
        print(", ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}" for k, v in rows[-1].items()),
              flush=True)
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workdir", type=Path, required=True, help="a finished synthetic DAG run's --directory")
    ap.add_argument("--setting", required=True, help="name of the lever setting the run used ('default': shipped)")
    ap.add_argument("--categories", nargs="+", default=["car", "chair"])
    ap.add_argument("--frames", type=int, default=50, help="frames per held-out sequence")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/generalization.csv"))
    ap.add_argument("--append", action="store_true", help="add the rows to an existing --out")
    ap.add_argument("--n-train", type=int, default=None, help="training sequences (read from the VpDR-Net "
                    "checkpoint when there is one)")
    ap.add_argument("--metric", type=int, choices=(0, 1), default=None, help="metric poses (RGBD); read from "
                    "the VpDR-Net checkpoint when there is one")
    a = ap.parse_args(argv)
    rows = other_settings(a.out, a.setting) if a.append else []
    for cat in a.categories:
        rows += category_rows(a.workdir, cat, a.setting, a.frames, a.seed, a.n_train,
                              None if a.metric is None else bool(a.metric))
    write_csv(a.out, rows, COLUMNS)


if __name__ == "__main__":
    main()
