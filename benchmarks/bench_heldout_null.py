"""How good does held-out e_R look for a network with no category frame at all? (CSV)

Run from the repository root::

    python benchmarks/bench_heldout_null.py [--out benchmarks/results/heldout_null.csv] [--trials 300]

The null model answers every frame of a sequence with the true pose turned by one random heading
(about the vertical) per sequence, plus per-frame rotation noise: exact relative poses inside each
sequence, as a network would give that learnt a frame tied to something fixed within one video
(the sun, the room) and nothing shared across objects. Cameras are the generator's walk-arounds
(config/learn.yaml's 30-36 frames). T_G is fitted on the frames it scores, as ``heldout_e_R`` of
benchmarks/bench_generalization.py does. Per (sequences, noise): percentiles over trials of the
median e_R, and the share of trials below 40 deg.
"""

from __future__ import annotations

import argparse

import numpy as np
from _bench import write_csv

from vpdr.geometry.rotation import so3_exp
from vpdr.metrics.pose import absolute_pose_errors, fit_global_similarity
from vpdr.synth.config import SynthConfig
from vpdr.synth.path import walkaround


def null_heldout_e_R(rng: np.random.Generator, n_sequences: int, noise_deg: float, cfg: SynthConfig) -> float:
    """Median e_R (deg) of one draw of the null model over ``n_sequences`` walk-arounds."""
    centre, size = np.array([0.0, 0.0, 0.7]), 4.5
    R_gt, T_gt, R_p, T_p = [], [], [], []
    for _ in range(n_sequences):
        path = walkaround(rng, cfg, centre, size)
        R, T = path["R"], path["T"]
        H = so3_exp(np.array([0.0, 0.0, rng.uniform(0.0, 2.0 * np.pi)]))  # this sequence's own heading
        R2 = R @ H
        T2 = (R @ (centre - H @ centre)[:, None])[..., 0] + T
        if noise_deg > 0:
            w = rng.normal(0.0, np.deg2rad(noise_deg) / np.sqrt(3.0), size=(len(R), 3))
            R2 = so3_exp(w) @ R2
        R_gt.append(R)
        T_gt.append(T)
        R_p.append(R2)
        T_p.append(T2)
    R_gt, T_gt, R_p, T_p = map(np.concatenate, (R_gt, T_gt, R_p, T_p))
    tg = fit_global_similarity(R_gt, T_gt, R_p, T_p, with_scale=True)
    return float(np.median(absolute_pose_errors(R_gt, T_gt, R_p, T_p, tg)[0]))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="benchmarks/results/heldout_null.csv")
    ap.add_argument("--trials", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    cfg = SynthConfig(n_frames=(30, 36), max_step_deg=0)
    rows = []
    for n_seq in (4, 20):
        for noise in (0.0, 15.0):
            rng = np.random.default_rng(a.seed)
            m = np.array([null_heldout_e_R(rng, n_seq, noise, cfg) for _ in range(a.trials)])
            rows.append({"n_sequences": n_seq, "noise_deg": noise, "trials": a.trials,
                         "e_R_p10": float(np.percentile(m, 10)), "e_R_p25": float(np.percentile(m, 25)),
                         "e_R_p50": float(np.median(m)), "share_below_40": float(np.mean(m < 40.0))})
            print(rows[-1], flush=True)
    write_csv(a.out, rows)


if __name__ == "__main__":
    main()
