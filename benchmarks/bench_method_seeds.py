"""VpDR-Net against a baseline over training runs: is it below VPNet + aligned beyond the runs' spread?
(CSV; reads recorded rows, trains nothing)

Run from the repository root::

    python benchmarks/bench_method_seeds.py [--rows benchmarks/recorded/generalization.csv] --category car
        --vpdr SETTING ... --baseline SETTING ... [--baseline-method vpnet_aligned]
        [--out benchmarks/results/method_seeds.csv]

Reads the bench's rows of VpDR-Net (``method`` vpdr) under the ``--vpdr`` settings and of the
baseline under the ``--baseline`` settings (one training run each, e.g. the run seeds of one setup),
and writes one row per metric: the two methods' means over their runs, Welch's 90% interval on the
difference and the one-sided p of "VpDR-Net is better" (``p_better``) and "worse" (``p_worse``), the
Benjamini-Hochberg q of ``p_better`` over this call's metrics, and a verdict
(:func:`vpdr.evaluate.seeds.compare_runs`). The methods' runs are not paired: the same seed draws
other samples for another network.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

from _bench import add_bh_q, write_csv

from vpdr.evaluate.seeds import compare_runs

# metric: lower is better (every one here is an error): the paper's table 1 columns (e_R, e_C) on the
# single images and the validation images, and how the held-out videos' views agree
METRICS = {"single_image_e_R": True, "validation_single_image_e_R": True, "single_image_e_C_rel": True,
           "heldout_e_R": True, "cross_sequence_e_R_rel": True}


def runs_of(rows: list[dict], category: str, method: str, settings: list[str]) -> dict[str, list[float]]:
    """{metric: [value of each setting's row]} for ``method`` in ``category``; a setting without a row
    is an error (a typo would otherwise drop a run silently)."""
    out: dict[str, list[float]] = {k: [] for k in METRICS}
    for s in settings:
        r = [r for r in rows if r["category"] == category and r["method"] == method and r["setting"] == s]
        if not r:
            raise KeyError(f"no {method} row for {category} with setting {s!r}")
        for k in METRICS:
            if r[-1].get(k, "") != "":
                out[k].append(float(r[-1][k]))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rows", type=Path, default=Path("benchmarks/recorded/generalization.csv"))
    ap.add_argument("--category", default="car")
    ap.add_argument("--vpdr", nargs="+", required=True, metavar="SETTING", help="VpDR-Net's runs")
    ap.add_argument("--baseline", nargs="+", required=True, metavar="SETTING", help="the baseline's runs")
    ap.add_argument("--baseline-method", default="vpnet_aligned", choices=("vpnet_aligned", "vpnet_supervised"))
    ap.add_argument("--level", type=float, default=0.90, help="two-sided level of the interval")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/method_seeds.csv"))
    a = ap.parse_args(argv)
    if not a.rows.exists():
        sys.exit(f"{a.rows}: no such file; give the bench's CSV (benchmarks/learn_bench.sh writes it) with --rows")
    with a.rows.open(newline="") as f:
        rows = list(csv.DictReader(f))
    try:
        ours = runs_of(rows, a.category, "vpdr", a.vpdr)
        base = runs_of(rows, a.category, a.baseline_method, a.baseline)
    except KeyError as e:
        sys.exit(f"{a.rows}: {e.args[0]}; check the setting names (the CSV's `setting` column)")
    out = []
    for k, lower in METRICS.items():
        c = compare_runs(ours[k], base[k], lower_is_better=lower, level=a.level)
        out.append({"category": a.category, "method": "vpdr", "baseline": a.baseline_method, "metric": k,
                    "lower_is_better": lower, **c})
    add_bh_q(out, "p_better", "q_better")  # q over this call's rows
    for c in out:
        print(f"{c['metric']:28s} VpDR-Net {c['variant_mean']:6.2f} (n={c['n_variant']}) {a.baseline_method} "
              f"{c['reference_mean']:6.2f} (n={c['n_reference']}) diff {c['mean_diff']:+6.2f} "
              f"[{c['diff_lo']:+.2f}, {c['diff_hi']:+.2f}] p_better {c['p_better']:.3f} (q {c['q_better']:.3f}): "
              f"{c['verdict']}")
    write_csv(a.out, out)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
