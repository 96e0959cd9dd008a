"""What can an answer reach on the "object box removed" single images without seeing the object?
Image-blind floors of that control, and a network's answer split into its viewpoint angles (CSV).

Run from the repository root on a synthetic DAG run that ``bench_generalization.py`` has scored (it
reuses that bench's test set and its validation single images, ``resources/synth/<c>/validation_single``)::

    python benchmarks/bench_box_cue.py --workdir RUN [--categories car chair] [--n-heldout 4]
        [--checkpoint vpdr=PATH ...] [--setting NAME] [--out benchmarks/results/box_cue.csv]

``bench_generalization.py``'s ``object_removed_e_R`` fills the object's mask box with a flat colour;
with 50 scored images and T_G fitted on the other 50 (supp. eq. 3: Umeyama on camera centres) an
answer that ignores the image spreads widely. One row per category and answer (``answer``):

- ``blind``: the test images' own true poses shuffled (``bench_generalization.blind_medians``);
- ``azimuth_blind``: each image's true elevation and in-plane angle (what a ground plane or
  horizon around the box can show) with the azimuth of another image
  (:func:`vpdr.geometry.viewpoint_angles` about the test cameras' level frame);
- ``box_only``: the true pose of the validation image (training-split instances, never the test
  instances) whose mask box is nearest (:func:`vpdr.evaluate.diagnose.box_only_poses`): what the
  box's shape and place alone carry;
- ``<method>`` (``--checkpoint``): the network's answer on the "object box removed" images.

For the draws (``blind``, ``azimuth_blind``: ``--draws``, 1000) ``e_R`` is the median of the
draws' medians with their 10th percentile in ``e_R_p10``; for the others ``e_R`` is the median over
the scored images, and ``p_blind`` / ``p_azimuth_blind`` are the shares of the two kinds of draws
at or below it (small = beats that floor). ``azimuth_err``, ``elevation_err``, ``inplane_err``
(deg, medians; answers after T_G, in the level frame of the test cameras) say which angle an answer
gets right. The held-out sequences (the last ``--n-heldout`` rendered: the DAG trains on the first
``n_train_sequences``) name the validation instances, so the training sequences need not be on
disk; RGBD sequences (a ``depth`` folder) give metric poses.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from _bench import write_csv  # benchmarks/ is on sys.path when run as a script
from bench_generalization import METHODS, blind_medians, predict, validation_set

from vpdr.evaluate.diagnose import box_only_poses, edited_images
from vpdr.evaluate.run import absolute_errors, load_vpdr, load_vpnet
from vpdr.evaluate.testsets import load_single_image
from vpdr.geometry import level_camera, viewpoint_angles, viewpoint_rotation
from vpdr.metrics.pose import adjust_poses

COLUMNS = ["category", "setting", "answer", "e_R", "e_R_p10", "p_blind", "p_azimuth_blind", "azimuth_err",
           "elevation_err", "inplane_err", "n_single_images", "n_reference_images"]


def azimuth_blind_medians(ts, metric: bool, frame: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    """(n,) median e_R (deg) of answers with each image's true elevation and in-plane angle and the
    azimuth of another image (a seeded permutation), T_G fitted as to any answer."""
    rng = np.random.default_rng(seed)
    ang = viewpoint_angles(ts.R, frame)
    out = np.empty(n)
    for k in range(n):
        a = ang.copy()
        a[:, 2] = ang[rng.permutation(len(ang)), 2]
        # T unchanged: the camera orbits the object, which stays where it was in the image
        out[k] = np.median(absolute_errors(ts, viewpoint_rotation(a, frame), ts.T, metric)[0])
    return out


def angle_errors(ts, R, T, metric: bool, frame: np.ndarray) -> dict:
    """Median |error| (deg) of each viewpoint angle of the scored images' answers after T_G."""
    tg = absolute_errors(ts, R, T, metric)[2]
    Ra = adjust_poses(R, T, tg)[0]
    d = viewpoint_angles(Ra[ts.test], frame) - viewpoint_angles(ts.R[ts.test], frame)
    d = np.abs(np.rad2deg(np.angle(np.exp(1j * d))))  # wrapped to [0, 180]
    return {"inplane_err": float(np.median(d[:, 0])), "elevation_err": float(np.median(d[:, 1])),
            "azimuth_err": float(np.median(d[:, 2]))}


def box_cue_rows(workdir: Path, category: str, n_heldout: int, checkpoints: dict[str, Path], setting: str,
                 n_validation: int = 20, n_validation_images: int = 200, draws: int = 1000,
                 seed: int = 0) -> list[dict]:
    synth = workdir / "resources" / "synth" / category
    if not (synth / "testset").is_dir():
        raise FileNotFoundError(f"{synth}/testset: no single-image test set (run the DAG first)")
    single = load_single_image(synth / "testset")
    names = sorted(p.name for p in (synth / "sequences").iterdir())
    if len(names) < n_heldout or n_heldout < 1:
        raise ValueError(f"{synth}/sequences: {len(names)} sequences, --n-heldout {n_heldout}")
    held = names[-n_heldout:]
    val = validation_set(workdir, category, held, n_validation_images, n_validation)
    metric = (synth / "sequences" / held[0] / "depth").is_dir()
    frame = level_camera(single.R)
    blind = blind_medians(single, metric, n=draws, seed=seed)
    az_blind = azimuth_blind_medians(single, metric, frame, draws, seed)
    base = {"category": category, "setting": setting, "n_single_images": int(single.test.sum()),
            "n_reference_images": len(val)}
    rows = [{**base, "answer": name, "e_R": float(np.median(m)), "e_R_p10": float(np.percentile(m, 10))}
            for name, m in (("blind", blind), ("azimuth_blind", az_blind))]
    answers = {"box_only": box_only_poses(single, val)}
    if checkpoints:
        imgs, K = edited_images(single, "object box removed")
        for method, path in checkpoints.items():
            model = load_vpdr(path) if method == "vpdr" else load_vpnet(path)
            answers[method] = predict(method, model, imgs, K)
    for name, (R, T) in answers.items():
        e = float(np.median(absolute_errors(single, R, T, metric)[0]))
        rows.append({**base, "answer": name, "e_R": e, "p_blind": float(np.mean(blind <= e)),
                     "p_azimuth_blind": float(np.mean(az_blind <= e)), **angle_errors(single, R, T, metric, frame)})
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workdir", type=Path, required=True, help="a synthetic DAG run's --directory")
    ap.add_argument("--categories", nargs="+", default=["car", "chair"])
    ap.add_argument("--n-heldout", type=int, default=4, help="held-out sequences (the last ones rendered)")
    ap.add_argument("--checkpoint", nargs="*", default=[], metavar="METHOD=PATH",
                    help=f"networks to score on the box-removed images (METHOD one of {METHODS}; one category)")
    ap.add_argument("--setting", default="", help="the checkpoints' setting name (as in generalization.csv)")
    ap.add_argument("--validation-instances", type=int, default=20, help="as bench_generalization.py")
    ap.add_argument("--validation-images", type=int, default=200, help="as bench_generalization.py")
    ap.add_argument("--draws", type=int, default=1000, help="image-blind answers per kind")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/box_cue.csv"))
    a = ap.parse_args(argv)
    ckpts = {}
    for item in a.checkpoint:
        method, _, path = item.partition("=")
        if method not in METHODS or not path:
            ap.error(f"--checkpoint {item!r}: expected METHOD=PATH with METHOD one of {METHODS}")
        ckpts[method] = Path(path)
    if ckpts and len(a.categories) != 1:
        ap.error("--checkpoint scores one category: name it with --categories")
    rows = []
    for c in a.categories:
        rows += box_cue_rows(a.workdir, c, a.n_heldout, ckpts, a.setting, a.validation_instances,
                             a.validation_images, a.draws, a.seed)
    for r in rows:
        print(", ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}" for k, v in r.items()), flush=True)
    write_csv(a.out, rows, COLUMNS)


if __name__ == "__main__":
    main()
