"""How well does the aligned baseline's alignment put the training videos in one frame? (CSV, one row
per sequence.)

Run from the repository root on a finished synthetic DAG run that trained VPNet + aligned (it needs
``results/alignment/<c>.json`` and the generator's ground truth)::

    python benchmarks/bench_alignment.py --workdir RUN [--categories car chair]
        [--out benchmarks/results/alignment.csv]

Each sequence's poses moved by its alignment (what VPNet + aligned trains on) are compared with the
true poses after *one* rotation shared by all sequences (the chordal mean of the per-frame
``R_true^T R_aligned``: the alignment's reference frame is arbitrary, but it must be the same for
every video). ``e_R`` is the median over the sequence's frames (deg): a video the alignment turned
round stands out at ~180.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from _bench import write_csv  # benchmarks/ is on sys.path when run as a script
from scipy.spatial.transform import Rotation

from vpdr.baselines.train import aligned_poses, supervised_poses
from vpdr.geometry import geodesic_angle

COLUMNS = ["category", "sequence", "e_R", "n_frames"]


def alignment_rows(workdir: Path, category: str) -> list[dict]:
    path = workdir / "results" / "alignment" / f"{category}.json"
    if not path.exists():
        raise FileNotFoundError(f"{path}: no alignment (run the DAG to results/models/{category}/vpnet_aligned)")
    sims = json.loads(path.read_text())
    truth = workdir / "resources" / "synth" / category / "ground_truth"
    names, aligned, true = [], [], []
    for store in sorted(sims):
        name = Path(store).stem
        aligned.append(aligned_poses(workdir / store, {k: np.asarray(v) for k, v in sims[store].items()})[0])
        true.append(supervised_poses(workdir / store, truth / name)[0])
        names.append(name)
    q = np.concatenate([g.transpose(0, 2, 1) @ a for a, g in zip(aligned, true, strict=True)])
    Q = Rotation.from_matrix(q).mean().as_matrix()  # the one reference-frame rotation
    return [{"category": category, "sequence": n, "e_R": float(np.median(np.rad2deg(geodesic_angle(a, g @ Q)))),
             "n_frames": len(a)} for n, a, g in zip(names, aligned, true, strict=True)]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workdir", type=Path, required=True, help="a finished synthetic DAG run's --directory")
    ap.add_argument("--categories", nargs="+", default=["car", "chair"])
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/alignment.csv"))
    a = ap.parse_args(argv)
    rows = [r for c in a.categories for r in alignment_rows(a.workdir, c)]
    for c in a.categories:
        e = np.array([r["e_R"] for r in rows if r["category"] == c])
        print(f"{c}: {len(e)} sequences, median e_R {np.median(e):.1f} deg, {int((e > 90).sum())} over 90 deg, "
              f"{int((e > 30).sum())} over 30", flush=True)
    write_csv(a.out, rows, COLUMNS)


if __name__ == "__main__":
    main()
