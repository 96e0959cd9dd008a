"""Does a trained viewpoint network answer in a frame tied to something fixed within each video? (CSV)

Run from the repository root on a finished synthetic run with oracle stores (config/learn.yaml's DAG)::

    python benchmarks/bench_frame_cues.py --workdir RUN --checkpoint RUN/results/models/car/vpdr/stage1.pt
        --setting NAME [--out benchmarks/results/frame_cues.csv] [--append] [--permutations 2000]

Stage 1 only asks that the two views of a pair agree, so any cue fixed within one video can carry
its frame: the object's shape (shared by every video: the frame we want), but also the sun's
direction or the room's walls, which the generator draws at random per scene. A network that reads
the sun fits its training pairs and still answers in a different frame for every video, so single
images of new scenes come out at chance.

Per sequence s (training and held-out), the gauge Q_s (3, 3) that best maps the truth onto the
network's answers (``P ~ R_true Q_s``; Q_s: the network's frame to the object's canonical frame) is
fitted on its frames. If the frame followed a cue at azimuth c_s about the vertical (the sun's, or
the room's yaw), ``Rz(-c_s) Q_s`` would be the same for every sequence. Per cue the CSV gives the
spread of the gauges (median pairwise angle, deg) before and after that correction, the same after
the cue values are shuffled across sequences (median and 5th percentile of ``--permutations``
draws) and ``p``: the share of shuffles whose spread is at most the observed one. ``none`` is the
spread of Q_s itself; a shared frame has a small one. ``answer_range_within`` and
``truth_range_within``: per sequence, the median angle of the answers (and of the true rotations) to
their mean, the median over sequences; a network that has not fitted its videos answers in a
narrower range than the truth's.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from _bench import cpu_name, other_settings, write_csv
from bench_relative_probe import fit_rotation, load_frames
from bench_stage1_levers import predict_rotations
from scipy.spatial.transform import Rotation

from vpdr.geometry import geodesic_angle
from vpdr.io import sequence as seqio
from vpdr.train.checkpoint import load_model


def rot_z(angle: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations by ``angle`` (N,) radians about +z."""
    return Rotation.from_euler("z", np.asarray(angle)[:, None]).as_matrix()


def spread(Q: np.ndarray) -> float:
    """Median pairwise angle (deg) of rotations Q (N, 3, 3)."""
    a, b = np.triu_indices(len(Q), 1)
    return float(np.degrees(np.median(geodesic_angle(Q[a], Q[b]))))


def around_mean(R: np.ndarray) -> float:
    """Median angle (deg) of rotations R (N, 3, 3) to their mean rotation (SciPy's chordal mean)."""
    mean = Rotation.from_matrix(R).mean().as_matrix()
    return float(np.degrees(np.median(geodesic_angle(R, np.broadcast_to(mean, R.shape)))))


def scene_cues(synth: Path, names: list[str]) -> dict[str, np.ndarray]:
    """Per sequence, the azimuths (rad, about the canonical +z) of the generator's per-scene cues."""
    metas = [json.loads((synth / "ground_truth" / n / seqio.META).read_text())["scene"] for n in names]
    sun = np.array([m["sun"] for m in metas])
    return {"sun_azimuth": np.arctan2(sun[:, 1], sun[:, 0]),
            "room_yaw": np.deg2rad([m["room_yaw_deg"] for m in metas])}


def cue_rows(Q: np.ndarray, cues: dict, n_perm: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    rows = [{"cue": "none", "spread": spread(Q)}]
    for name, c in cues.items():
        null = np.array([spread(rot_z(-rng.permutation(c)) @ Q) for _ in range(n_perm)])
        obs = spread(rot_z(-c) @ Q)
        rows.append({"cue": name, "spread": obs, "spread_shuffled_median": float(np.median(null)),
                     "spread_shuffled_p05": float(np.percentile(null, 5)), "p": float(np.mean(null <= obs))})
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workdir", type=Path, required=True)
    ap.add_argument("--checkpoint", type=Path, required=True, help="a VpDR-Net checkpoint (stage1.pt)")
    ap.add_argument("--category", default="car")
    ap.add_argument("--setting", required=True, help="a name for the run (a column)")
    ap.add_argument("--permutations", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="benchmarks/results/frame_cues.csv")
    ap.add_argument("--append", action="store_true", help="keep the other settings' rows of --out")
    a = ap.parse_args(argv)

    d = load_frames(a.workdir, a.category)
    P = predict_rotations(load_model(a.checkpoint)[0], d["images"])
    synth = a.workdir / "resources" / "synth" / a.category
    stores = a.workdir / "results" / "stores" / "oracle" / a.category
    train = sorted(p.stem for p in stores.glob("*.zarr"))
    names = train + sorted(p.name for p in (synth / "sequences").iterdir() if p.name not in train)
    rows = []
    for split, label in ((0, "train"), (1, "heldout")):
        seqs = np.unique(d["seq"][d["split"] == split])
        Q = np.stack([fit_rotation(P[d["seq"] == s], d["R_gt"][d["seq"] == s]) for s in seqs])
        # how well one gauge explains each sequence's answers (a frame of its own, per video)
        within = np.median([np.degrees(np.median(geodesic_angle(P[d["seq"] == s], d["R_gt"][d["seq"] == s] @ q)))
                            for s, q in zip(seqs, Q, strict=True)])
        # how far the answers of one video range against the truth's range over the same frames
        # (the runs that do not fit their pairs answer in a narrower one)
        ranges = {k: float(np.median([around_mean(X[d["seq"] == s]) for s in seqs]))
                  for k, X in (("answer_range_within", P), ("truth_range_within", d["R_gt"]))}
        cues = scene_cues(synth, [names[s] for s in seqs])
        for r in cue_rows(Q, cues, a.permutations, a.seed):
            rows.append({"category": a.category, "setting": a.setting, "split": label,
                         "n_sequences": len(seqs), "within_sequence_e_R": float(within), **ranges, **r,
                         "checkpoint": str(a.checkpoint.name), "cpu": cpu_name()})
    keys = ["category", "setting", "split", "n_sequences", "within_sequence_e_R", "answer_range_within",
            "truth_range_within", "cue", "spread",
            "spread_shuffled_median", "spread_shuffled_p05", "p", "checkpoint", "cpu"]
    rows = (other_settings(a.out, a.setting) if a.append else []) + rows
    print(write_csv(a.out, rows, keys))
    for r in rows:
        if r["setting"] == a.setting:
            print({k: (round(v, 3) if isinstance(v, float) else v) for k, v in r.items() if k != "cpu"})


if __name__ == "__main__":
    main()
