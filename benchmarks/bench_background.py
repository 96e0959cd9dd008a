"""Where does a trained VpDR-Net read the viewpoint from? Pose errors on edited test images (CSV).

Run from the repository root on the working directory of a finished synthetic DAG run (it needs
the generator's object masks)::

    python benchmarks/bench_background.py --workdir WORKDIR [--categories car chair]
        [--methods vpdr noaug] [--out benchmarks/results/background.csv]

For each category and method (``results/models/<category>/<method>/stage2.pt``, else
``stage1.pt``), both test sets (the single-image set and the held-out sequences: the
generator's sequences that the checkpoint was not trained on, ``--frames`` random frames each)
are scored in the variants of :func:`vpdr.evaluate.diagnose.background_dependence` (original,
grey / other background, object removed, object crop, and resampled to the checkpoint's
training intrinsics). Rows: ``category, method, test_set,
variant`` and table 1's columns. Accuracy, not speed: no timings.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from _bench import write_csv  # benchmarks/ is on sys.path when run as a script

from vpdr.evaluate.diagnose import background_dependence
from vpdr.evaluate.run import EvalConfig
from vpdr.evaluate.testsets import as_training_views, load_heldout_sequences, load_single_image
from vpdr.train import load_checkpoint, load_model


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workdir", type=Path, required=True, help="a finished synthetic DAG run's --directory")
    ap.add_argument("--categories", nargs="+", default=["car", "chair"])
    ap.add_argument("--methods", nargs="+", default=["vpdr"])
    ap.add_argument("--frames", type=int, default=50, help="frames per held-out sequence")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/background.csv"))
    a = ap.parse_args()
    cfg = EvalConfig()
    rows = []
    for cat in a.categories:
        synth = a.workdir / "resources" / "synth" / cat
        for method in a.methods:
            d = a.workdir / "results" / "models" / cat / method
            ckpt = d / "stage2.pt" if (d / "stage2.pt").exists() else d / "stage1.pt"
            model = load_model(ckpt)[0].eval()
            ck = load_checkpoint(ckpt)
            trained, metric = set(ck["sequences"]), all(ck["metric"])
            held = sorted(p for p in (synth / "sequences").iterdir() if f"{cat}/{p.name}" not in trained)
            testsets = [load_single_image(synth / "testset", cfg.fit_fraction)]
            if held:
                testsets.append(load_heldout_sequences(held, [synth / "ground_truth" / p.name for p in held],
                                                       a.frames, a.seed))
                testsets[-1] = as_training_views(testsets[-1], ck.get("input", {}), model.config.height,
                                                 model.config.width)
            for ts in testsets:
                for r in background_dependence(model, ts, metric, cfg, seed=a.seed, K_train=ck.get("K_train")):
                    row = {"category": cat, "method": method, "test_set": ts.name, **r}
                    rows.append(row)
                    print(", ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()),
                          flush=True)
    print("wrote", write_csv(a.out, rows))


if __name__ == "__main__":
    main()
