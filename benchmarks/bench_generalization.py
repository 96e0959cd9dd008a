"""Does the learned category tell the viewpoint of a new image? One row per category and method (CSV).

Run from the repository root on the working directory of a finished synthetic DAG run (it needs
the generator's single-image test set, held-out sequences and object masks)::

    python benchmarks/bench_generalization.py --workdir RUN --setting NAME
        [--categories car chair] [--methods vpdr vpnet_aligned vpnet_supervised]
        [--out benchmarks/results/generalization.csv] [--append]

For ``vpdr`` (``results/models/<c>/vpdr/stage2.pt``, else ``stage1.pt``), ``vpnet_aligned`` and
``vpnet_supervised``, on single images of unseen instances in unseen scenes (T_G fitted on the
first half, errors on the rest, as in the posest table) and on the held-out sequences (the
generator's sequences the checkpoint did not train on; cut to the object the way the checkpoint's
training views were):

- ``single_image_e_R``, ``heldout_e_R``: median absolute rotation error (deg);
- ``single_image_e_C``: median camera-centre error of the single images after the same T_G (GT
  units: the generator's metres), and ``single_image_e_C_rel`` the same over the scored images'
  median true camera distance from the object (the paper's second pose metric; comparable across
  categories);
- ``cross_sequence_e_R_rel``: median relative rotation error over pairs of held-out frames from
  *different* sequences (no T_G involved: does the network put two scenes in one frame?);
- ``object_removed_e_R``: single images with the object's box filled by a flat colour (the
  answer should then be at chance, ~ 90-120 deg: it must come from the object);
- ``heldout_e_R_loso``: held-out frames with T_G fitted on the *other* held-out sequences (leave
  one sequence out): ``heldout_e_R`` fits T_G on the very frames it scores, which a network that
  answers in a frame of its own per scene (the sun, the room) also passes with a few sequences;
- ``heldout_object_removed_e_R``: held-out frames with the object's box filled (the held-out
  answer's own control);
- ``object_removed_blind_p``: the share of image-blind answers whose median single-image e_R is at
  or below ``object_removed_e_R`` (1000 answers, each the test images' own true poses shuffled: the
  right pose distribution, no image; T_G is fitted to them as to any answer). With 50 scored images
  a blind answer's median spreads widely (on the no-scene-cues car and chair test sets: median 125
  deg, below 100 in a quarter of the draws), so a fixed threshold cannot tell chance from a
  remaining cue; a small p says the filled image still carries one;
- ``flip_rate``: share of single images more than 150 deg off (front/back confusions);
- ``validation_single_image_e_R``, ``validation_flip_rate``: the same single-image protocol on
  *training-split* instances no model trained on (the held-out sequences' objects, then never-filmed
  ones: ``--validation-instances``, 20; ``--validation-images``, 200, half of them scored; new views
  and scenes: ``resources/synth/<c>/validation_single``, rendered once with the run's generator
  settings). The test instances are never used to choose a setting: these columns are what a
  setting is chosen on;
- ``single_image_e_R_val_fit`` (``_ci90``, ``flip_rate_val_fit``): every test image scored with
  T_G fitted on all the validation images instead, as the paper does for Pascal3D (supp. "Absolute
  pose evaluation protocol": T_G from the held-out *training* set, then used on the test set). The
  fit is Umeyama on camera centres: with 20-40% of the predicted centres on the wrong side of the
  object it can turn every answer, so where it is fitted matters (README "Where T_G is fitted");
- ``single_image_e_R_identity``: every test image scored with no T_G at all. Only meaningful for
  ``vpnet_supervised``, which is trained in the generator's frame: it is that network's own error,
  with nothing of the fit in it;
- ``single_image_AP_eR``, ``single_image_AP_eC``: do the confidences rank the single images? AP
  (the posest table's: "accurate" is e_R < 30 deg, e_C < 0.25 x the median camera distance) with the
  images ranked by ``confidence``: ``sigma`` (VpDR-Net's -sigma_R / -sigma_T), ``random`` (uniform
  scores seeded by ``--seed`` and the checkpoint's run seed: the paper's NoProb rows, whose sigma
  heads were never trained; read from the checkpoint's ``prob``, or ``--vpdr-confidence``) or
  ``bins`` (VPNet's arg-max bin probability);
  ``single_image_accurate_R`` / ``_C`` the share of accurate images, what random scores reach on
  average (AP above it is the ranking's own); ``validation_AP_eR`` (``_eC``, ``validation_accurate_*``)
  the same on the validation images (twice as many scored); ``single_image_rho_R`` (``_C``,
  ``validation_rho_*``): Spearman's rho of the confidence with minus the error (1: the errors in
  the confidences' order; 0 on average for random scores), which, unlike AP, still tells a ranking
  apart where nearly every answer is "accurate";
- ``*_ci90``: bootstrap 90% interval of those medians (differences inside it are noise).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import scipy.stats
from _bench import other_settings, write_csv  # benchmarks/ is on sys.path when run as a script

from vpdr.config import from_dict
from vpdr.evaluate.diagnose import edited_images
from vpdr.evaluate.predictions import vpdr_outputs, vpnet_outputs
from vpdr.evaluate.run import (
    EvalConfig,
    absolute_errors,
    checkpoint_views,
    confidence_ap,
    load_vpdr,
    load_vpnet,
    sigmas_trained,
)
from vpdr.evaluate.testsets import as_training_views, load_heldout_sequences, load_single_image
from vpdr.geometry import geodesic_angle
from vpdr.metrics.pose import absolute_pose_errors, fit_global_similarity, median_camera_distance, relative_pose_errors
from vpdr.synth import SynthConfig, generate_testset
from vpdr.train import load_checkpoint

METHODS = ("vpdr", "vpnet_aligned", "vpnet_supervised")
FLIP_DEG = 150.0
COLUMNS = ["category", "method", "setting", "single_image_e_R", "heldout_e_R", "cross_sequence_e_R_rel",
           "object_removed_e_R", "flip_rate", "training_stores", "n_train_sequences", "n_single_images",
           "n_heldout_frames", "validation_single_image_e_R", "validation_flip_rate",
           "single_image_e_R_ci90", "validation_single_image_e_R_ci90", "n_validation_images",
           "heldout_e_R_loso", "heldout_object_removed_e_R", "object_removed_blind_p", "single_image_e_C",
           "single_image_e_C_rel", "single_image_e_R_val_fit", "single_image_e_R_val_fit_ci90",
           "flip_rate_val_fit", "single_image_e_R_identity", "confidence", "single_image_AP_eR",
           "single_image_AP_eC", "single_image_accurate_R", "single_image_accurate_C", "validation_AP_eR",
           "validation_AP_eC", "validation_accurate_R", "validation_accurate_C", "single_image_rho_R",
           "single_image_rho_C", "validation_rho_R", "validation_rho_C"]
CONFIDENCES = ("auto", "sigma", "random")
BLIND_DRAWS = 1000


def median_ci90(e: np.ndarray, seed: int = 0) -> str:
    """Bootstrap 90% interval of the median of ``e`` (degrees), "lo-hi": with 50 scored images and
    20-35% front/back flips the median moves by tens of degrees between resamples."""
    r = scipy.stats.bootstrap((e,), np.median, confidence_level=0.9, n_resamples=2000, method="percentile",
                              random_state=np.random.default_rng(seed))
    return f"{r.confidence_interval.low:.1f}-{r.confidence_interval.high:.1f}"


def run_config(workdir: Path) -> dict:
    """The run's resolved generator config and seed (Snakemake writes none; the synth sequences'
    meta.json carry theirs): ``{"config": {...}, "seed": int, ...}``."""
    metas = sorted((workdir / "resources" / "synth").glob("*/ground_truth/*/meta.json"))
    if not metas:
        raise ValueError(f"{workdir}/resources/synth: no ground_truth/*/meta.json (run the DAG first)")
    return json.loads(metas[0].read_text())


def validation_set(workdir: Path, category: str, held_names: list[str], n_images: int, n_instances: int):
    """The single-image protocol on ``n_instances`` training-split instances that no model trained
    on: the held-out sequences' instances, then the training split's next instances (indices past
    every rendered sequence: never filmed). Rendered once into ``resources/synth/<c>/validation_single``
    with the run's generator settings. (The held-out sequences alone are 4 instances in
    config/learn.yaml: too few to choose a setting with.)"""
    synth = workdir / "resources" / "synth" / category
    out = synth / "validation_single"
    idx = [int(re.sub(r"\D", "", n)) for n in held_names]
    last = max(int(re.sub(r"\D", "", p.name)) for p in (synth / "sequences").iterdir())
    idx += list(range(last + 1, last + 1 + max(0, n_instances - len(idx))))
    if (out / "annotations.json").exists():
        ann = json.loads((out / "annotations.json").read_text())
        have = sorted(ann["instances"])
        if have != sorted(f"val{i:03d}" for i in idx) or len(ann["images"]) != n_images:
            raise ValueError(f"{out}: made for instances {have} ({len(ann['images'])} images), not "
                             f"{[f'val{i:03d}' for i in idx]} ({n_images}); delete the folder to render it again")
    else:
        meta = run_config(workdir)
        generate_testset(category, out, from_dict(SynthConfig, meta["config"], "synth"), seed=int(meta["seed"]),
                         n_images=n_images, validation_instances=idx)
    return load_single_image(out)


def checkpoint_path(workdir: Path, category: str, method: str, vpdr: Path | None = None) -> Path:
    """The DAG's checkpoint of ``method``; ``vpdr`` replaces VpDR-Net's (e.g. a lever run's)."""
    if method == "vpdr" and vpdr is not None:
        return Path(vpdr)
    d = workdir / "results" / "models" / category / method
    if method == "vpdr":
        return d / "stage2.pt" if (d / "stage2.pt").exists() else d / "stage1.pt"
    return d / "model.pt"


def predict(method: str, model, images: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Predicted world-to-camera R (N, 3, 3), T (N, 3) (network units) for test images (N, H, W, 3)."""
    return predict_with_confidence(method, model, images, K)[:2]


def predict_with_confidence(method: str, model, images: np.ndarray, K: np.ndarray):
    """R (N, 3, 3), T (N, 3) as :func:`predict`, and the network's own confidences of R and of T
    (N,) each: -sigma_R, -sigma_T for VpDR-Net, the arg-max bin probability (both) for VPNet."""
    if method == "vpdr":
        p = vpdr_outputs(model, images, K, with_clouds=False)
        conf_R, conf_T = -p["sigma_R"], -p["sigma_T"]
    else:
        p = vpnet_outputs(model, images, K)
        conf_R = conf_T = p["confidence"]
    return p["R"].astype(np.float64), p["T"].astype(np.float64), conf_R, conf_T


def confidence_kind(method: str, checkpoint: dict | None, choice: str = "auto") -> str:
    """Which confidences rank a method's answers: ``bins`` (VPNet), else ``choice``, where ``auto``
    is ``random`` for a VpDR-Net checkpoint trained without the probabilistic losses (``prob``
    False; the paper scores NoProb with random confidences) and ``sigma`` otherwise (checkpoints
    written before ``prob`` was recorded count as trained with it: say ``random`` for those)."""
    if method != "vpdr":
        return "bins"
    if choice != "auto":
        return choice
    return "random" if checkpoint is not None and not sigmas_trained(checkpoint) else "sigma"


def blind_medians(ts, metric: bool, n: int = BLIND_DRAWS, seed: int = 0) -> np.ndarray:
    """(n,) median e_R (deg) of image-blind answers on the single-image protocol: each answer is the
    test set's true poses in a seeded random order (T_G fitted to it as to a network's answer)."""
    rng = np.random.default_rng(seed)
    return np.array([np.median(absolute_errors(ts, ts.R[p], ts.T[p], metric)[0])
                     for p in (rng.permutation(len(ts.R)) for _ in range(n))])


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
                  n_train: int | None = None, metric: bool | None = None, n_validation: int = 20,
                  n_validation_images: int = 200, methods=METHODS, vpdr_checkpoint: Path | None = None,
                  vpdr_confidence: str = "auto") -> list[dict]:
    synth = workdir / "resources" / "synth" / category
    single = load_single_image(synth / "testset")
    ckpts = {m: checkpoint_path(workdir, category, m, vpdr_checkpoint) for m in methods}
    ckpts = {m: p for m, p in ckpts.items() if p.exists()}
    if not ckpts:
        raise ValueError(f"{workdir}/results/models/{category}: no checkpoint of {methods} (run the DAG first)")
    names = sorted(p.name for p in (synth / "sequences").iterdir())
    vpdr_ckpt = checkpoint_path(workdir, category, "vpdr", vpdr_checkpoint)
    ck = None
    if vpdr_ckpt.exists():  # VpDR-Net checkpoints name their training sequences; VPNet's do not
        ck = load_checkpoint(vpdr_ckpt)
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
    val = validation_set(workdir, category, [p.name for p in held_dirs], n_validation_images, n_validation)
    views = checkpoint_views(ckpts)
    kinds = sorted(p.name for p in (workdir / "results" / "stores").iterdir() if (p / category).is_dir())
    stores = "+".join(kinds)  # oracle (the generator's cameras in a random gauge) or recon
    blind = blind_medians(single, metric, seed=seed)
    ap_cfg = EvalConfig()  # the posest table's "accurate"
    rows = []
    for method, path in ckpts.items():
        model = load_vpdr(path) if method == "vpdr" else load_vpnet(path)
        c = model.config
        ts_held = as_training_views(held, views, c.height, c.width)
        R, T, conf_R, conf_T = predict_with_confidence(method, model, single.images, single.K)
        e_single, e_C_single, _ = absolute_errors(single, R, T, metric)
        kind = confidence_kind(method, ck, vpdr_confidence)
        # random scores drawn per training run: one draw shared by every run seed would make the
        # seeds' comparisons of AP and rho rest on that one draw
        run_seed = int(ck.get("seed", 0)) if ck is not None else 0
        if kind == "random":
            conf_R = conf_T = np.random.default_rng([seed, run_seed, 0]).uniform(size=len(R))
        ap_single = confidence_ap(single, e_single, e_C_single, conf_R, conf_T, ap_cfg)
        Rh, Th = predict(method, model, ts_held.images, ts_held.K)
        e_held = absolute_errors(ts_held, Rh, Th, metric)[0]
        t = ts_held.test
        pairs = cross_sequence_pairs(ts_held.group[t], 20_000, np.random.default_rng(seed))
        e_rel = relative_pose_errors(ts_held.R[t], ts_held.T[t], Rh[t], Th[t], pairs=pairs)[0]
        e_loso = leave_one_sequence_out(ts_held, Rh, Th, metric)
        imgs_h, K_h = edited_images(ts_held, "object box removed")
        Rhr, Thr = predict(method, model, imgs_h, K_h)
        e_held_removed = absolute_errors(dataclasses.replace(ts_held, images=imgs_h, K=K_h), Rhr, Thr, metric)[0]
        Rv, Tv, conf_Rv, conf_Tv = predict_with_confidence(method, model, val.images, val.K)
        e_val, e_C_val, _ = absolute_errors(val, Rv, Tv, metric)
        if kind == "random":
            conf_Rv = conf_Tv = np.random.default_rng([seed, run_seed, 1]).uniform(size=len(Rv))
        ap_val = confidence_ap(val, e_val, e_C_val, conf_Rv, conf_Tv, ap_cfg)
        tg_val = fit_global_similarity(val.R, val.T, Rv, Tv, with_scale=not metric)
        e_val_fit = absolute_pose_errors(single.R, single.T, R, T, tg_val)[0]
        e_identity = np.degrees(geodesic_angle(R, single.R))
        imgs, K = edited_images(single, "object box removed")
        Rr, Tr = predict(method, model, imgs, K)
        e_removed = absolute_errors(dataclasses.replace(single, images=imgs, K=K), Rr, Tr, metric)[0]
        rows.append({
            "category": category, "method": method, "setting": setting,
            "single_image_e_R": float(np.median(e_single)), "heldout_e_R": float(np.median(e_held)),
            "cross_sequence_e_R_rel": float(np.median(e_rel)), "object_removed_e_R": float(np.median(e_removed)),
            "flip_rate": float(np.mean(e_single > FLIP_DEG)), "training_stores": stores,
            "n_train_sequences": len(trained), "n_single_images": int(single.test.sum()),
            "n_heldout_frames": int(t.sum()), "validation_single_image_e_R": float(np.median(e_val)),
            "validation_flip_rate": float(np.mean(e_val > FLIP_DEG)),
            "single_image_e_R_ci90": median_ci90(e_single, seed),
            "validation_single_image_e_R_ci90": median_ci90(e_val, seed), "n_validation_images": len(e_val),
            "heldout_e_R_loso": float(np.median(e_loso)),
            "heldout_object_removed_e_R": float(np.median(e_held_removed)),
            "object_removed_blind_p": float(np.mean(blind <= np.median(e_removed))),
            "single_image_e_C": float(np.median(e_C_single)),
            "single_image_e_C_rel": float(np.median(e_C_single) / median_camera_distance(single.R[single.test],
                                                                                     single.T[single.test])),
            "single_image_e_R_val_fit": float(np.median(e_val_fit)),
            "single_image_e_R_val_fit_ci90": median_ci90(e_val_fit, seed),
            "flip_rate_val_fit": float(np.mean(e_val_fit > FLIP_DEG)),
            "single_image_e_R_identity": float(np.median(e_identity)),
            "confidence": kind, **{f"single_image_{k}": v for k, v in ap_single.items()},
            **{f"validation_{k}": v for k, v in ap_val.items()},
        })
        print(", ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}" for k, v in rows[-1].items()),
              flush=True)
    return rows


def leave_one_sequence_out(ts, R, T, metric: bool) -> np.ndarray:
    """e_R (deg) of each held-out sequence's frames with T_G fitted on the other sequences' frames.

    Args:
        ts: held-out TestSet (``group``: the sequence of each frame); R: (N, 3, 3), T: (N, 3) predicted.
    """
    errs = []
    for g in np.unique(ts.group[ts.test]):
        part = dataclasses.replace(ts, fit=ts.test & (ts.group != g), test=ts.test & (ts.group == g))
        errs.append(absolute_errors(part, R, T, metric)[0])
    return np.concatenate(errs)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workdir", type=Path, required=True, help="a finished synthetic DAG run's --directory")
    ap.add_argument("--setting", required=True, help="name of the lever setting the run used ('default': shipped)")
    ap.add_argument("--categories", nargs="+", default=["car", "chair"])
    ap.add_argument("--frames", type=int, default=50, help="frames per held-out sequence")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/generalization.csv"))
    ap.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS),
                    help="the checkpoints to score (those present of these)")
    ap.add_argument("--append", action="store_true", help="add the rows to an existing --out (rows of the "
                    "same setting and method are replaced)")
    ap.add_argument("--n-train", type=int, default=None, help="training sequences (read from the VpDR-Net "
                    "checkpoint when there is one)")
    ap.add_argument("--metric", type=int, choices=(0, 1), default=None, help="metric poses (RGBD); read from "
                    "the VpDR-Net checkpoint when there is one")
    ap.add_argument("--validation-instances", type=int, default=20, help="training-split instances of the "
                    "validation single images (the held-out sequences' first, then never-filmed ones)")
    ap.add_argument("--validation-images", type=int, default=200, help="validation single images (half fit "
                    "the alignment T_G, half are scored)")
    ap.add_argument("--vpdr-checkpoint", type=Path, help="score this VpDR-Net checkpoint instead of the DAG's "
                    "(one category; e.g. a bench_stage1_levers.py run's levers/<setting>/stage1.pt)")
    ap.add_argument("--vpdr-confidence", choices=CONFIDENCES, default="auto", help="what ranks VpDR-Net's "
                    "answers for AP: its sigmas, or random scores (NoProb); auto: the checkpoint's 'prob'")
    a = ap.parse_args(argv)
    if a.vpdr_checkpoint is not None and len(a.categories) != 1:
        ap.error("--vpdr-checkpoint scores one category: name it with --categories")
    rows = []
    for cat in a.categories:
        rows += category_rows(a.workdir, cat, a.setting, a.frames, a.seed, a.n_train,
                              None if a.metric is None else bool(a.metric), a.validation_instances,
                              a.validation_images, tuple(a.methods), a.vpdr_checkpoint, a.vpdr_confidence)
    # read at the end: a run started meanwhile on the same --out keeps its rows
    write_csv(a.out, (other_settings(a.out, a.setting, a.methods) if a.append else []) + rows, COLUMNS)


if __name__ == "__main__":
    main()
