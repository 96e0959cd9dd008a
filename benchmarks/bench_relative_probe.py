"""Is the relative-pose signal of a run's training videos learnable, and does one frame emerge? (CSV)

Run from the repository root on a finished synthetic run with oracle stores (config/learn.yaml)::

    python benchmarks/bench_relative_probe.py --workdir RUN [--category car] [--steps 4000]
        [--seeds 0] [--out benchmarks/results/relative_probe.csv]

A cheap stand-in for VpDR-Net's stage 1 (minutes, not 45): frozen ImageNet EfficientNet-Lite0
features (blocks 10 and 15 average-pooled to 3x3) of 96x128 object crops (the true mask's box
enlarged by 1.1, as the test crops), and an MLP head to a rotation (6D), trained with Adam either
only on relative rotations of frame pairs of one training sequence (``relative``: the stores'
cameras, in a random gauge per sequence) or on the true absolute rotations (``supervised``: the
ceiling of these features). Per run: the training pairs' relative error; absolute e_R after one
rotation fitted on the training frames (training frames, held-out sequences, single images), and
single images with the rotation fitted on the first half of them (the posest protocol); the
relative error between frames of *different* held-out sequences (no alignment); and the median
angle between the rotations that align each training sequence on its own (0 when one frame is
shared; ~126 deg for random ones).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from _bench import cpu_name, write_csv

from vpdr.data.crops import crop_frame, expand_box, mask_box
from vpdr.evaluate.testsets import load_single_image
from vpdr.geometry import geodesic_angle
from vpdr.geometry.rotation import rotation_6d_to_matrix
from vpdr.io import open_store
from vpdr.io import sequence as seqio
from vpdr.models.efficientnet import EfficientNetLite0

H, W = 96, 128
FEATURE_BLOCKS = (10, 15)


def _crop(image: np.ndarray, K: np.ndarray, mask: np.ndarray) -> np.ndarray:
    return crop_frame(image, K, expand_box(mask_box(mask), 1.1, H / W), (H, W))["image"]


def load_frames(workdir: Path, category: str) -> dict:
    """Crops (N, H, W, 3), true R (N, 3, 3), store R (N, 3, 3; NaN outside training), sequence
    index (N,; -1 for single images) and split (N,; 0 train, 1 held-out, 2 single image)."""
    synth = workdir / "resources" / "synth" / category
    stores = workdir / "results" / "stores" / "oracle" / category
    train = sorted(p.stem for p in stores.glob("*.zarr"))
    if not train:
        raise ValueError(f"{stores}: no oracle stores (run config/learn.yaml's DAG first)")
    held = sorted(p.name for p in (synth / "sequences").iterdir() if p.name not in train)
    out = {k: [] for k in ("images", "R_gt", "R_store", "seq", "split")}
    for k, name in enumerate(train + held):
        gt = seqio.read_cameras(synth / "ground_truth" / name / seqio.CAMERAS)
        with np.load(synth / "ground_truth" / name / seqio.FRAMES) as z:
            masks = z["mask"]
        if name in train:
            s = open_store(stores / f"{name}.zarr")
            p = s.poses()
            images, K, R_store = s["images"][...], p["K"], p["R"]
            frames = p["frame_ids"]
        else:
            files = seqio.list_frames(synth / "sequences" / name / seqio.RGB_DIR)
            images = np.stack([seqio.read_rgb(f) for f in files])
            K, R_store, frames = gt["K"], np.full_like(gt["R"], np.nan), np.arange(len(files))
        for i, f in enumerate(frames):
            out["images"].append(_crop(images[i], K[i], masks[f]))
            out["R_gt"].append(gt["R"][f])
            out["R_store"].append(R_store[i])
            out["seq"].append(k)
            out["split"].append(0 if name in train else 1)
    ts = load_single_image(synth / "testset")
    for i in range(len(ts.images)):
        out["images"].append(ts.images[i])
        out["R_gt"].append(ts.R[i])
        out["R_store"].append(np.full((3, 3), np.nan))
        out["seq"].append(-1)
        out["split"].append(2)
    d = {k: np.asarray(v) for k, v in out.items()}
    d["test_fit"] = ts.fit
    return d


@torch.no_grad()
def features(images: np.ndarray) -> torch.Tensor:
    """(N, D) frozen features of (N, H, W, 3) uint8 crops (eval mode; the model's own input scaling)."""
    net = EfficientNetLite0.from_pretrained().eval()
    feats = []
    for b in range(0, len(images), 64):
        x = torch.from_numpy(images[b:b + 64]).permute(0, 3, 1, 2).float() / 255.0
        h = net.stem((x - 0.5) / 0.5)
        parts = []
        for i, blk in enumerate(net._blocks):
            h = blk(h)
            if i in FEATURE_BLOCKS:
                parts.append(F.adaptive_avg_pool2d(h, 3).flatten(1))
        feats.append(torch.cat(parts, 1))
    return torch.cat(feats)


def fit_rotation(P: np.ndarray, G: np.ndarray) -> np.ndarray:
    """(3, 3) rotation Q minimising sum ||P_i - G_i Q||: one gauge for predictions P against truth G
    (orthogonal Procrustes by SVD, written out: three lines)."""
    U, _, Vt = np.linalg.svd(np.einsum("nji,njk->ik", G, P))
    return U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt


def train_head(X: torch.Tensor, d: dict, mode: str, steps: int, seed: int) -> np.ndarray:
    """Predicted rotations (N, 3, 3) of every frame after training the head on the training split."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    tr = np.flatnonzero(d["split"] == 0)
    mu, sd = X[tr].mean(0), X[tr].std(0) + 1e-3
    Xn = (X - mu) / sd
    head = torch.nn.Sequential(torch.nn.Linear(X.shape[1], 256), torch.nn.ReLU(), torch.nn.Linear(256, 256),
                               torch.nn.ReLU(), torch.nn.Linear(256, 6))
    opt = torch.optim.Adam(head.parameters(), lr=1e-3)
    R_gt = torch.tensor(d["R_gt"], dtype=torch.float32)
    R_store = torch.tensor(d["R_store"], dtype=torch.float32)
    by_seq = [tr[d["seq"][tr] == s] for s in np.unique(d["seq"][tr])]
    for _ in range(steps):
        if mode == "supervised":
            idx = rng.choice(tr, 128, replace=False)
            loss = ((rotation_6d_to_matrix(head(Xn[idx])) - R_gt[idx]) ** 2).sum((1, 2)).mean()
        else:  # 256 pairs of frames of one sequence each: only R_j R_i^T of the stores
            pairs = np.array([rng.choice(by_seq[s], 2, replace=False) for s in rng.integers(0, len(by_seq), 256)])
            Ri, Rj = (rotation_6d_to_matrix(head(Xn[pairs[:, k]])) for k in (0, 1))
            target = R_store[pairs[:, 1]] @ R_store[pairs[:, 0]].transpose(1, 2)
            loss = ((Rj @ Ri.transpose(1, 2) - target) ** 2).sum((1, 2)).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        return rotation_6d_to_matrix(head(Xn)).double().numpy()


def _rel(R: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    return R[j] @ np.transpose(R[i], (0, 2, 1))


def scores(P: np.ndarray, d: dict) -> dict:
    """The probe's figures (median degrees) for predictions P (N, 3, 3)."""
    G, seq, split = d["R_gt"], d["seq"], d["split"]
    tr, ho, te = (np.flatnonzero(split == k) for k in (0, 1, 2))

    def med(a, b):
        return float(np.degrees(np.median(geodesic_angle(a, b))))

    def pairs(idx, same: bool):
        i, j = np.meshgrid(idx, idx)
        keep = (seq[i] == seq[j]) == same
        keep &= i != j
        return i[keep], j[keep]

    Q = fit_rotation(P[tr], G[tr])
    i, j = pairs(tr, True)
    hi, hj = pairs(ho, False)
    fit, scored = te[d["test_fit"]], te[~d["test_fit"]]
    gauges = [fit_rotation(P[seq == s], G[seq == s]) for s in np.unique(seq[tr])]
    a, b = np.triu_indices(len(gauges), 1)
    gauges = np.stack(gauges)
    return {
        "train_pairs_rel": med(_rel(P, i, j), _rel(G, i, j)),
        "train_abs": med(P[tr], G[tr] @ Q), "heldout_abs": med(P[ho], G[ho] @ Q),
        "single_image_abs": med(P[te], G[te] @ Q),
        "single_image_abs_half_fit": med(P[scored], G[scored] @ fit_rotation(P[fit], G[fit])),
        "heldout_cross_sequence_rel": med(_rel(P, hi, hj), _rel(G, hi, hj)),
        "gauge_spread": med(gauges[a], gauges[b]),
        "n_train_frames": len(tr), "n_heldout_frames": len(ho), "n_single_images": len(te),
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workdir", type=Path, required=True)
    ap.add_argument("--category", default="car")
    ap.add_argument("--setting", default="", help="a name for the run's data (a column)")
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--out", default="benchmarks/results/relative_probe.csv")
    a = ap.parse_args(argv)
    torch.set_num_threads(2)
    t = time.perf_counter()
    d = load_frames(a.workdir, a.category)
    X = features(d["images"])
    print(f"{len(X)} crops, features {tuple(X.shape)}, {time.perf_counter() - t:.0f} s", flush=True)
    rows = []
    for mode in ("relative", "supervised"):
        for seed in a.seeds:
            t = time.perf_counter()
            row = {"category": a.category, "setting": a.setting, "mode": mode, "seed": seed, "steps": a.steps,
                   **scores(train_head(X, d, mode, a.steps, seed), d),
                   "seconds": time.perf_counter() - t, "cpu": cpu_name()}
            rows.append(row)
            print(row, flush=True)
    write_csv(a.out, rows)


if __name__ == "__main__":
    main()
