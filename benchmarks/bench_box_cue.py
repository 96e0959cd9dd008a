"""How much viewpoint does the object's box alone carry? The floor of the "object box removed" control
(CSV, one row per category).

Run from the repository root on a synthetic DAG run that ``bench_generalization.py`` has scored (it
reuses that bench's test set and its validation single images, ``resources/synth/<c>/validation_single``)::

    python benchmarks/bench_box_cue.py --workdir RUN [--categories car chair] [--n-heldout 4]
        [--out benchmarks/results/box_cue.csv]

``bench_generalization.py``'s ``object_removed_e_R`` fills the object's mask box with a flat colour:
what is left of the object is the box's shape and place in the crop, which changes with the
viewpoint (a chair seen from the side fills a wider box than from the front). This bench scores an
answer that sees nothing else: each single image gets the true pose of the validation image
(training-split instances, never the test instances) whose box is nearest
(:func:`vpdr.evaluate.diagnose.box_only_poses`), with T_G fitted as for any answer. Columns:

- ``box_only_e_R`` (deg, median over the scored single images) and its bootstrap ``_ci90``;
- ``box_only_blind_p``: share of image-blind answers (``bench_generalization.blind_medians``: the
  test images' own true poses shuffled) at or below it: small = the box alone beats chance;
- ``blind_median_e_R``: the median of those blind answers' medians (chance on this test set);
- ``box_only_flip_rate``: share more than 150 deg off.

A network's ``object_removed_e_R`` near ``box_only_e_R`` is explained by the box, not by the
background. The held-out sequences (the last ``--n-heldout`` rendered: the DAG trains on the first
``n_train_sequences``) name the validation instances, so the training sequences need not be on
disk; RGBD sequences (a ``depth`` folder) give metric poses.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from _bench import write_csv  # benchmarks/ is on sys.path when run as a script
from bench_generalization import FLIP_DEG, blind_medians, median_ci90, validation_set

from vpdr.evaluate.diagnose import box_only_poses
from vpdr.evaluate.run import absolute_errors
from vpdr.evaluate.testsets import load_single_image

COLUMNS = ["category", "box_only_e_R", "box_only_e_R_ci90", "box_only_blind_p", "blind_median_e_R",
           "box_only_flip_rate", "n_single_images", "n_reference_images"]


def box_cue_row(workdir: Path, category: str, n_heldout: int, n_validation: int = 20,
                n_validation_images: int = 200, seed: int = 0) -> dict:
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
    R, T = box_only_poses(single, val)
    e = absolute_errors(single, R, T, metric)[0]
    blind = blind_medians(single, metric, seed=seed)
    return {"category": category, "box_only_e_R": float(np.median(e)), "box_only_e_R_ci90": median_ci90(e, seed),
            "box_only_blind_p": float(np.mean(blind <= np.median(e))), "blind_median_e_R": float(np.median(blind)),
            "box_only_flip_rate": float(np.mean(e > FLIP_DEG)), "n_single_images": int(single.test.sum()),
            "n_reference_images": len(val)}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workdir", type=Path, required=True, help="a synthetic DAG run's --directory")
    ap.add_argument("--categories", nargs="+", default=["car", "chair"])
    ap.add_argument("--n-heldout", type=int, default=4, help="held-out sequences (the last ones rendered)")
    ap.add_argument("--validation-instances", type=int, default=20, help="as bench_generalization.py")
    ap.add_argument("--validation-images", type=int, default=200, help="as bench_generalization.py")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/box_cue.csv"))
    a = ap.parse_args(argv)
    rows = []
    for c in a.categories:
        rows.append(box_cue_row(a.workdir, c, a.n_heldout, a.validation_instances, a.validation_images, a.seed))
        print(", ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}" for k, v in rows[-1].items()),
              flush=True)
    write_csv(a.out, rows, COLUMNS)


if __name__ == "__main__":
    main()
