"""Do single images fail because their cameras differ from the training videos'? Pose errors on
single-image sets of the same unseen instances and views, rendered with training-like cameras (CSV).

Run from the repository root on the working directory of a finished synthetic DAG run::

    python benchmarks/bench_camera_gap.py --workdir RUN [--categories car] [--methods vpdr vpnet_supervised]
        [--setting NAME] [--out benchmarks/results/camera_gap.csv] [--append]

The generator's single-image set (``synth.test_*``) puts the camera where a crop of the object has
the focal ``test_focal`` (K_std's): in object sizes that is a fixed distance, unrelated to the
walk-around radius of the training videos. For each category this renders, with the run's seed
(same instances, azimuths and elevations; ``resources/synth/<c>/camera_gap/<variant>``, cached):

- ``testset``: the DAG's own set (as in the posest table);
- ``training_fov``: the full image rendered with the training videos' field of view;
- ``training_distance``: also ``test_focal`` set to the median focal of object crops of the
  *training* sequences' frames (cut as the training views are), so that the camera distance in
  object sizes follows the training videos' (nothing of the test set is used to choose it).

Rows: ``category, method, setting, variant, test_focal, fov_deg, distance_p10/p50/p90`` (camera distance /
object size), ``e_R`` (median, T_G on the first half), ``e_R_rel`` (all pairs: no T_G),
``flip_rate``; plus one row per method for the training sequences' own distances
(``variant = training_frames``, distances only).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np
from _bench import other_settings, write_csv  # benchmarks/ is on sys.path when run as a script
from bench_generalization import FLIP_DEG, METHODS, checkpoint_path, predict, run_config

from vpdr.config import from_dict
from vpdr.evaluate.run import absolute_errors, load_vpdr, load_vpnet
from vpdr.evaluate.testsets import crop_to_objects, load_heldout_sequences, load_single_image
from vpdr.io import sequence as seqio
from vpdr.metrics.pose import relative_pose_errors
from vpdr.synth import SynthConfig, generate_testset

COLUMNS = ["category", "method", "setting", "variant", "test_focal", "fov_deg", "distance_p10", "distance_p50",
           "distance_p90", "e_R", "e_R_rel", "flip_rate", "n_images"]
DIST_COLUMNS = ["distance_p10", "distance_p50", "distance_p90"]


def training_distances(synth: Path, names: list[str]) -> tuple[np.ndarray, list[tuple[Path, str]]]:
    """Camera distance / object size of every frame of the given walk-around sequences (those whose
    ground truth is still there), and those sequences as (ground-truth folder, name)."""
    d, seqs = [], []
    for n in names:
        gt = synth / "ground_truth" / n
        if not (gt / seqio.CAMERAS).exists():
            continue  # a run may have removed a training sequence's ground truth (temp outputs)
        cams = seqio.read_cameras(gt / seqio.CAMERAS)
        meta = json.loads((gt / seqio.META).read_text())
        centre = (np.asarray(meta["bbox_min"]) + np.asarray(meta["bbox_max"])) / 2
        C = -np.einsum("nji,nj->ni", cams["R"], cams["T"])
        d.append(np.linalg.norm(C - centre, axis=1) / meta["object_size"])
        seqs.append((gt, n))
    return np.concatenate(d), seqs


def crop_focal(synth: Path, seqs: list[tuple[Path, str]], cfg: SynthConfig, seed: int) -> float:
    """Median focal (pixels) of object crops of ``seqs``' frames at ``(test_height, test_width)``."""
    ts = load_heldout_sequences([synth / "sequences" / n for _, n in seqs], [g for g, _ in seqs], 20, seed)
    c = crop_to_objects(ts, cfg.test_crop_margin, cfg.test_height, cfg.test_width)
    return float(np.median(c.K[:, 0, 0]))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workdir", type=Path, required=True, help="a finished synthetic DAG run's --directory")
    ap.add_argument("--categories", nargs="+", default=["car"])
    ap.add_argument("--methods", nargs="+", default=list(METHODS))
    ap.add_argument("--n-images", type=int, default=None, help="images per variant (default: the run's)")
    ap.add_argument("--setting", default="levers", help="name of the run's lever setting (a column)")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/camera_gap.csv"))
    ap.add_argument("--append", action="store_true", help="add the rows to an existing --out")
    a = ap.parse_args(argv)
    rows = other_settings(a.out, a.setting) if a.append else []
    for cat in a.categories:
        synth = a.workdir / "resources" / "synth" / cat
        meta = run_config(a.workdir)
        cfg = from_dict(SynthConfig, meta["config"], "synth")
        seed = int(meta["seed"])
        ann = json.loads((synth / "testset" / "annotations.json").read_text())
        n_images = a.n_images or len(ann["images"])
        ckpts = {m: checkpoint_path(a.workdir, cat, m) for m in a.methods}
        ckpts = {m: p for m, p in ckpts.items() if p.exists()}
        if not ckpts:
            raise ValueError(f"{a.workdir}/results/models/{cat}: no checkpoint of {a.methods}")
        names = sorted(p.name for p in (synth / "sequences").iterdir())
        d_train, seqs = training_distances(synth, names)
        f_train = crop_focal(synth, seqs, cfg, seed)
        variants = {"testset": synth / "testset"}
        specs = {"training_fov": dataclasses.replace(cfg, test_fov_deg=(cfg.fov_deg, cfg.fov_deg)),
                 "training_distance": dataclasses.replace(cfg, test_fov_deg=(cfg.fov_deg, cfg.fov_deg),
                                                          test_focal=f_train)}
        for name, c in specs.items():
            out = synth / "camera_gap" / name
            if not (out / "annotations.json").exists():
                generate_testset(cat, out, c, seed=seed, n_images=n_images)
            variants[name] = out
        sets = {}
        for name, path in variants.items():
            ts = load_single_image(path)
            va = json.loads((path / "annotations.json").read_text())
            dist = np.array([r["viewpoint"]["distance"] / va["instances"][r["instance"]]["object_size"]
                             for r in va["images"]])
            fov = np.median([r["viewpoint"]["fov_deg"] for r in va["images"]])
            sets[name] = (ts, dist, float(va["K_std"][0][0]), float(fov))
        for method, p in ckpts.items():
            model = load_vpdr(p) if method == "vpdr" else load_vpnet(p)
            key = {"category": cat, "method": method, "setting": a.setting}
            rows.append({**key, "variant": "training_frames", "test_focal": f_train, "fov_deg": cfg.fov_deg,
                         **dict(zip(DIST_COLUMNS, np.percentile(d_train, [10, 50, 90]), strict=True)),
                         "n_images": len(d_train)})
            for name, (ts, dist, focal, fov) in sets.items():
                R, T = predict(method, model, ts.images, ts.K)
                e = absolute_errors(ts, R, T, metric=False)[0]
                t = ts.test
                e_rel = relative_pose_errors(ts.R[t], ts.T[t], R[t], T[t])[0]
                rows.append({**key, "variant": name, "test_focal": focal, "fov_deg": fov,
                             **dict(zip(DIST_COLUMNS, np.percentile(dist, [10, 50, 90]), strict=True)),
                             "e_R": float(np.median(e)), "e_R_rel": float(np.median(e_rel)),
                             "flip_rate": float(np.mean(e > FLIP_DEG)), "n_images": int(t.sum())})
                print(", ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}" for k, v in rows[-1].items()),
                      flush=True)
    write_csv(a.out, rows, COLUMNS)


if __name__ == "__main__":
    main()
