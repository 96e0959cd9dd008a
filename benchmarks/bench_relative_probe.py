"""Is the relative-pose signal of a run's training videos learnable, and does one frame emerge? (CSV)

Run from the repository root on a finished synthetic run with oracle stores (config/learn.yaml)::

    python benchmarks/bench_relative_probe.py --workdir RUN [--category car] [--steps 4000]
        [--seeds 0] [--colour rgb|grey|intensity_normalized] [--hidden 256] [--weight-decay 0] [--dropout 0]
        [--n-train-sequences N] [--out benchmarks/results/relative_probe.csv]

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

The head's options are the levers measured for "what makes one frame emerge across instances":
``--colour grey`` (the crops' luminance only: instance colours hidden), ``--background flat`` (the
object alone: every pixel off its true mask mid-grey), ``--hidden 0`` (a linear
head), ``--weight-decay`` (AdamW's decoupled decay), ``--dropout`` (on the input features) and
``--n-train-sequences`` (the first N training sequences only), ``--adversary`` (a classifier of which
training video a frame is from, on the head's hidden layer behind a gradient reversal) and ``--loss``
(stage 1's geodesic l_R or its Laplace L_R with a learned confidence instead of the chordal loss) and
``--pairs`` (pairs per step; stage 1 takes ``train.batch_size``, 8) and ``--upright`` (a term tying the
network frame's z axis to the world's up seen from each camera, from the video's own cameras: the
normal of their path's plane, signed by their image-down axes; videos are filmed upright).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from _bench import cpu_name, other_settings, write_csv

from vpdr.data.crops import crop_frame, expand_box, mask_box
from vpdr.evaluate.testsets import load_single_image
from vpdr.geometry import geodesic_angle
from vpdr.geometry.rotation import rotation_6d_to_matrix
from vpdr.io import open_store
from vpdr.io import sequence as seqio
from vpdr.losses.viewpoint import laplace_rotation_nll, rotation_loss
from vpdr.models.backbone import normalize_intensity
from vpdr.models.efficientnet import EfficientNetLite0
from vpdr.reconstruct.fuse import camera_frame_of_path

H, W = 96, 128
FEATURE_BLOCKS = (10, 15)


def _flat(image: np.ndarray, mask: np.ndarray, background: str) -> np.ndarray:
    """The image, or with ``background="flat"`` every pixel off the object's true mask mid-grey."""
    return np.where(mask[..., None], image, np.uint8(128)) if background == "flat" else image


def _crop(image: np.ndarray, K: np.ndarray, mask: np.ndarray, background: str = "keep") -> np.ndarray:
    return crop_frame(_flat(image, mask, background), K, expand_box(mask_box(mask), 1.1, H / W), (H, W))["image"]


def load_frames(workdir: Path, category: str, background: str = "keep") -> dict:
    """Crops (N, H, W, 3), true R (N, 3, 3), store R (N, 3, 3; NaN outside training), sequence
    index (N,; -1 for single images) and split (N,; 0 train, 1 held-out, 2 single image)."""
    synth = workdir / "resources" / "synth" / category
    stores = workdir / "results" / "stores" / "oracle" / category
    train = sorted(p.stem for p in stores.glob("*.zarr"))
    if not train:
        raise ValueError(f"{stores}: no oracle stores (run config/learn.yaml's DAG first)")
    held = sorted(p.name for p in (synth / "sequences").iterdir() if p.name not in train)
    out = {k: [] for k in ("images", "R_gt", "R_store", "up_store", "seq", "split")}
    for k, name in enumerate(train + held):
        gt = seqio.read_cameras(synth / "ground_truth" / name / seqio.CAMERAS)
        with np.load(synth / "ground_truth" / name / seqio.FRAMES) as z:
            masks = z["mask"]
        if name in train:
            s = open_store(stores / f"{name}.zarr")
            p = s.poses()
            images, K, R_store = s["images"][...], p["K"], p["R"]
            frames = p["frame_ids"]
            # the world's up seen from each camera (gauge-free): the path's plane normal, signed
            # against the cameras' image-down axes (videos are filmed upright)
            up_cam = R_store @ camera_frame_of_path(R_store, p["T"])["up"]
        else:
            files = seqio.list_frames(synth / "sequences" / name / seqio.RGB_DIR)
            images = np.stack([seqio.read_rgb(f) for f in files])
            K, R_store, frames = gt["K"], np.full_like(gt["R"], np.nan), np.arange(len(files))
            up_cam = np.full((len(files), 3), np.nan)
        for i, f in enumerate(frames):
            out["images"].append(_crop(images[i], K[i], masks[f], background))
            out["R_gt"].append(gt["R"][f])
            out["R_store"].append(R_store[i])
            out["up_store"].append(up_cam[i])
            out["seq"].append(k)
            out["split"].append(0 if name in train else 1)
    ts = load_single_image(synth / "testset")
    for i in range(len(ts.images)):
        out["images"].append(_flat(ts.images[i], ts.masks[i], background))
        out["R_gt"].append(ts.R[i])
        out["R_store"].append(np.full((3, 3), np.nan))
        out["up_store"].append(np.full(3, np.nan))
        out["seq"].append(-1)
        out["split"].append(2)
    d = {k: np.asarray(v) for k, v in out.items()}
    d["test_fit"] = ts.fit
    return d


@torch.no_grad()
def features(images: np.ndarray, colour: str = "rgb", grid: int = 3, blocks=FEATURE_BLOCKS) -> torch.Tensor:
    """(N, D) frozen features of (N, H, W, 3) uint8 crops (eval mode; the model's own input scaling).

    ``colour="grey"``: the crops' luminance (Rec. 601) in all three channels; ``"intensity_normalized"``:
    :func:`vpdr.models.backbone.normalize_intensity` (shading and shadows divided out). ``grid``: each block's map
    average-pooled to grid x grid cells (1 = global average pooling, what stage 1's head ends with)."""
    net = EfficientNetLite0.from_pretrained().eval()
    feats = []
    for b in range(0, len(images), 64):
        x = torch.from_numpy(images[b:b + 64]).permute(0, 3, 1, 2).float() / 255.0
        if colour == "grey":
            x = (0.299 * x[:, 0:1] + 0.587 * x[:, 1:2] + 0.114 * x[:, 2:3]).expand(-1, 3, -1, -1)
        elif colour == "intensity_normalized":
            x = normalize_intensity(x)
        h = net.stem((x - 0.5) / 0.5)
        parts = []
        for i, blk in enumerate(net._blocks):
            h = blk(h)
            if i in blocks:
                parts.append(F.adaptive_avg_pool2d(h, grid).flatten(1))
        feats.append(torch.cat(parts, 1))
    return torch.cat(feats)


def fit_rotation(P: np.ndarray, G: np.ndarray) -> np.ndarray:
    """(3, 3) rotation Q minimising sum ||P_i - G_i Q||: one gauge for predictions P against truth G
    (orthogonal Procrustes by SVD, written out: three lines)."""
    U, _, Vt = np.linalg.svd(np.einsum("nji,njk->ik", G, P))
    return U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt


def make_head(n_in: int, hidden: int, dropout: float, n_out: int = 6) -> torch.nn.Module:
    """An MLP (two hidden layers of ``hidden``) or, with ``hidden=0``, a linear map to the 6D rotation
    (and, with ``n_out=7``, a confidence)."""
    layers = [torch.nn.Dropout(dropout)] if dropout > 0 else []
    if hidden == 0:
        return torch.nn.Sequential(*layers, torch.nn.Linear(n_in, n_out))
    return torch.nn.Sequential(*layers, torch.nn.Linear(n_in, hidden), torch.nn.ReLU(),
                               torch.nn.Linear(hidden, hidden), torch.nn.ReLU(), torch.nn.Linear(hidden, n_out))


def pair_loss(Ri, Rj, target, sigma, loss: str) -> torch.Tensor:
    """Mean loss of predicted relative rotations ``Rj Ri^T`` against ``target`` (B, 3, 3).

    ``chordal``: squared Frobenius distance; ``geodesic``: stage 1's l_R (sqrt 2 x angle);
    ``laplace``: stage 1's L_R with the pair's summed confidences ``sigma`` (B,)."""
    R_rel = Rj @ Ri.transpose(1, 2)
    if loss == "chordal":
        return ((R_rel - target) ** 2).sum((1, 2)).mean()
    l_R = rotation_loss(R_rel, target)
    return (l_R if loss == "geodesic" else laplace_rotation_nll(l_R, sigma)).mean()


class _ReverseGradient(torch.autograd.Function):
    """Identity forward, gradient times -1 backward (Ganin & Lempitsky's gradient reversal; written
    here because torch has none): the head's hidden layer learns to defeat the sequence classifier."""

    @staticmethod
    def forward(ctx, x):
        return x.view_as(x)

    @staticmethod
    def backward(ctx, g):
        return -g


def train_head(X: torch.Tensor, d: dict, mode: str, steps: int, seed: int, hidden: int = 256,
               weight_decay: float = 0.0, dropout: float = 0.0, adversary: float = 0.0,
               loss: str = "chordal", pairs_per_step: int = 256, upright: float = 0.0,
               optimizer: str = "adam") -> np.ndarray:
    """Predicted rotations (N, 3, 3) of every frame after training the head on the training split.

    ``adversary > 0`` (MLP heads, relative mode): a linear classifier of the training sequence reads the
    head's last hidden layer through a gradient reversal; its cross-entropy, times ``adversary``, is
    added to the loss, so the hidden layer is pushed to carry no cue to which video a frame is from."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    tr = np.flatnonzero(d["split"] == 0)
    mu, sd = X[tr].mean(0), X[tr].std(0) + 1e-3
    Xn = (X - mu) / sd
    head = make_head(X.shape[1], hidden, dropout, 7 if loss == "laplace" else 6)
    if loss == "laplace":  # the confidence starts at stage 1's sigma_init (1.0; sigma_eps 1e-3)
        with torch.no_grad():
            head[-1].bias[6] = float(np.log(np.expm1(1.0)))
    R_gt = torch.tensor(d["R_gt"], dtype=torch.float32)
    R_store = torch.tensor(d["R_store"], dtype=torch.float32)
    up_store = torch.tensor(d["up_store"], dtype=torch.float32)
    train_seqs = np.unique(d["seq"][tr])
    by_seq = [tr[d["seq"][tr] == s] for s in train_seqs]
    if adversary > 0 and hidden == 0:
        raise ValueError("--adversary needs an MLP head (--hidden > 0)")
    classifier = torch.nn.Linear(hidden, len(train_seqs)) if adversary > 0 else torch.nn.Identity()
    params = [*head.parameters(), *classifier.parameters()]
    if optimizer == "sgd":  # stage 1's (the paper's): SGD lr 0.01, momentum 0.9
        opt = torch.optim.SGD(params, lr=0.01, momentum=0.9, weight_decay=weight_decay)
    else:
        opt = torch.optim.AdamW(params, lr=1e-3, weight_decay=weight_decay)
    for _ in range(steps):
        if mode == "supervised":
            idx = rng.choice(tr, 128, replace=False)
            total = ((rotation_6d_to_matrix(head(Xn[idx])[:, :6]) - R_gt[idx]) ** 2).sum((1, 2)).mean()
        else:  # 256 pairs of frames of one sequence each: only R_j R_i^T of the stores
            which = rng.integers(0, len(by_seq), pairs_per_step)
            pairs = np.array([rng.choice(by_seq[s], 2, replace=False) for s in which])
            hid = [head[:-1](Xn[pairs[:, k]]) for k in (0, 1)]
            yi, yj = (head[-1](h) for h in hid)
            Ri, Rj = rotation_6d_to_matrix(yi[:, :6]), rotation_6d_to_matrix(yj[:, :6])
            target = R_store[pairs[:, 1]] @ R_store[pairs[:, 0]].transpose(1, 2)
            sigma = F.softplus(yi[:, 6]) + F.softplus(yj[:, 6]) + 2e-3 if loss == "laplace" else None
            total = pair_loss(Ri, Rj, target, sigma, loss)
            if upright > 0:  # the network frame's z axis is the world's up seen from the camera
                both = np.concatenate([pairs[:, 0], pairs[:, 1]])
                z = torch.cat([Ri, Rj])[:, :, 2]
                total = total + upright * ((z - up_store[both]) ** 2).sum(1).mean()
            if adversary > 0:
                logits = classifier(_ReverseGradient.apply(torch.cat(hid)))
                total = total + adversary * F.cross_entropy(logits, torch.from_numpy(np.concatenate([which, which])))
        opt.zero_grad()
        total.backward()
        opt.step()
    head.eval()
    with torch.no_grad():
        return rotation_6d_to_matrix(head(Xn)[:, :6]).double().numpy()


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
    def flips(idx):  # share of frames > 150 deg off after the training frames' rotation: turned round
        return float(np.mean(np.degrees(geodesic_angle(P[idx], G[idx] @ Q)) > 150.0))

    return {
        "train_pairs_rel": med(_rel(P, i, j), _rel(G, i, j)),
        "train_abs": med(P[tr], G[tr] @ Q), "heldout_abs": med(P[ho], G[ho] @ Q),
        "single_image_abs": med(P[te], G[te] @ Q),
        "single_image_abs_half_fit": med(P[scored], G[scored] @ fit_rotation(P[fit], G[fit])),
        "heldout_cross_sequence_rel": med(_rel(P, hi, hj), _rel(G, hi, hj)),
        "gauge_spread": med(gauges[a], gauges[b]),
        "train_flip_rate": flips(tr), "heldout_flip_rate": flips(ho), "single_image_flip_rate": flips(te),
        "n_train_frames": len(tr), "n_heldout_frames": len(ho), "n_single_images": len(te),
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workdir", type=Path, required=True)
    ap.add_argument("--category", default="car")
    ap.add_argument("--setting", default="", help="a name for the run's data (a column)")
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--colour", choices=("rgb", "grey", "intensity_normalized"), default="rgb")
    ap.add_argument("--background", choices=("keep", "flat"), default="keep",
                    help="flat: everything off the object's true mask mid-grey (the object's appearance alone)")
    ap.add_argument("--grid", type=int, default=3, help="features pooled to grid x grid cells (1 = global)")
    ap.add_argument("--blocks", type=int, nargs="+", default=list(FEATURE_BLOCKS),
                    help="EfficientNet blocks whose maps are the features (10: last of the stride-16 stage, the "
                    "deepest in stage 1's hypercolumn; 15: the last, stride 32)")
    ap.add_argument("--hidden", type=int, default=256, help="hidden width of the MLP head; 0 = linear")
    ap.add_argument("--weight-decay", type=float, default=0.0)
    ap.add_argument("--dropout", type=float, default=0.0, help="dropout on the input features")
    ap.add_argument("--adversary", type=float, default=0.0, help="weight of a sequence classifier on the "
                    "head's hidden layer behind a gradient reversal (0 = none)")
    ap.add_argument("--loss", choices=("chordal", "geodesic", "laplace"), default="chordal",
                    help="relative mode's loss: squared Frobenius, or stage 1's l_R or L_R")
    ap.add_argument("--pairs", type=int, default=256, help="relative mode's pairs per step (stage 1: batch_size)")
    ap.add_argument("--upright", type=float, default=0.0, help="weight of the up-direction term (relative "
                    "mode): R_hat e_z against the video's own up seen from the camera (0 = none)")
    ap.add_argument("--optimizer", choices=("adam", "sgd"), default="adam",
                    help="AdamW lr 1e-3, or stage 1's SGD lr 0.01 momentum 0.9")
    ap.add_argument("--n-train-sequences", type=int, default=0, help="the first N training sequences (0 = all)")
    ap.add_argument("--modes", nargs="+", choices=("relative", "supervised"), default=["relative", "supervised"])
    ap.add_argument("--cache", type=Path, help="a .pt file keeping the crops' features between runs on one "
                    "workdir and colour (written when absent)")
    ap.add_argument("--out", default="benchmarks/results/relative_probe.csv")
    ap.add_argument("--append", action="store_true", help="add the rows to an existing --out (a rerun of "
                    "one --setting replaces its rows)")
    a = ap.parse_args(argv)
    torch.set_num_threads(2)
    t = time.perf_counter()
    d = load_frames(a.workdir, a.category, a.background)
    if a.cache and a.cache.exists():
        X = torch.load(a.cache)
        if len(X) != len(d["images"]):
            raise ValueError(f"{a.cache}: features of {len(X)} crops, the run has {len(d['images'])}: "
                             "delete the cache")
    else:
        X = features(d["images"], a.colour, a.grid, tuple(a.blocks))
        if a.cache:
            torch.save(X, a.cache)
    if a.n_train_sequences:
        train_seqs = np.unique(d["seq"][d["split"] == 0])
        keep = ~((d["split"] == 0) & ~np.isin(d["seq"], train_seqs[:a.n_train_sequences]))
        d = {k: (v[keep] if k != "test_fit" else v) for k, v in d.items()}
        X = X[torch.from_numpy(keep)]
    print(f"{len(X)} crops, features {tuple(X.shape)}, {time.perf_counter() - t:.0f} s", flush=True)
    rows = []
    levers = {"colour": a.colour, "background": a.background, "grid": a.grid,
              "blocks": "+".join(map(str, a.blocks)), "hidden": a.hidden,
              "weight_decay": a.weight_decay, "dropout": a.dropout,
              "adversary": a.adversary, "loss": a.loss, "pairs": a.pairs, "upright": a.upright,
              "optimizer": a.optimizer,
              "n_train_sequences": len(np.unique(d["seq"][d["split"] == 0]))}
    for mode in a.modes:
        for seed in a.seeds:
            t = time.perf_counter()
            P = train_head(X, d, mode, a.steps, seed, a.hidden, a.weight_decay, a.dropout,
                           a.adversary if mode == "relative" else 0.0, a.loss, a.pairs, a.upright, a.optimizer)
            row = {"category": a.category, "setting": a.setting, "mode": mode, "seed": seed, "steps": a.steps,
                   **levers, **scores(P, d),
                   "seconds": time.perf_counter() - t, "cpu": cpu_name()}
            rows.append(row)
            print(row, flush=True)
    # read at the end: a run started meanwhile on the same --out keeps its rows
    write_csv(a.out, (other_settings(a.out, a.setting) if a.append else []) + rows)


if __name__ == "__main__":
    main()
