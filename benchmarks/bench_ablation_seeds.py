"""The paper's ablations over training seeds: is each one worse than the full model beyond the seeds'
spread? (CSV; reads recorded rows, trains nothing)

Run from the repository root::

    python benchmarks/bench_ablation_seeds.py [--rows benchmarks/recorded/generalization.csv]
        --prefix no_scene_cues_car_asym_ablation_ --category car [--row full:1=SETTING ...]
        [--out benchmarks/results/ablation_seeds.csv]

Reads the bench's VpDR-Net rows whose ``setting`` is ``<prefix><variant>_seed<n>`` (variant ``full``,
``full_noprob``, ``full_nodepth``, ``noaug``: learn_bench.sh's ablation runs) and writes one row per
ablation and metric (the errors, and the AP of the confidences where the rows have it): the per-seed
differences from the full model of the same seed, their mean and 90% Student-t interval, the
one-sided p that the ablation is worse (paired; Welch's unpaired beside it), ``q_worse`` (p adjusted
for the number of rows compared at once, Benjamini-Hochberg) and a verdict
(:func:`vpdr.evaluate.seeds.compare_over_seeds`).
"""

from __future__ import annotations

import argparse
import csv
import re
import sys
from pathlib import Path

from _bench import add_bh_q, write_csv

from vpdr.evaluate.seeds import compare_over_seeds

VARIANTS = {"full_noprob": "NoProb", "full_nodepth": "NoDepth", "noaug": "NoAug"}
# metric: lower is better (errors) or not (AP: do the confidences rank the answers?)
METRICS = {"single_image_e_R": True, "validation_single_image_e_R": True, "cross_sequence_e_R_rel": True,
           "single_image_e_C_rel": True, "single_image_AP_eR": False, "single_image_AP_eC": False,
           "validation_AP_eR": False, "validation_AP_eC": False}
# --metrics rank: how well the confidences put the errors in order, beyond AP's threshold (Spearman's
# rho; higher is better), compared as a family of its own so that the q values above keep their count
RANK_METRICS = {"single_image_rho_R": False, "single_image_rho_C": False, "validation_rho_R": False,
                "validation_rho_C": False}


def seed_table(rows: list[dict], prefix: str, category: str, extra: dict[str, tuple[str, int]] | None = None,
               metrics: dict[str, bool] = METRICS) -> dict[str, dict[str, dict[int, float]]]:
    """{variant: {metric: {seed: value}}} from the bench's rows (VpDR-Net, one category); ``extra``
    names rows by setting that the pattern does not match: {setting: (variant, seed)}."""
    pat = re.compile(re.escape(prefix) + r"(?P<variant>[a-z_]+?)_seed(?P<seed>\d+)$")
    extra = extra or {}
    out: dict[str, dict[str, dict[int, float]]] = {}
    for r in rows:
        if r["method"] != "vpdr" or r["category"] != category:
            continue
        if r["setting"] in extra:
            variant, seed = extra[r["setting"]]
        elif m := pat.match(r["setting"]):
            variant, seed = m["variant"], int(m["seed"])
        else:
            continue
        for k in metrics:
            if r.get(k, "") != "":
                out.setdefault(variant, {}).setdefault(k, {})[seed] = float(r[k])
    return out


def parse_extra(items: list[str]) -> dict[str, tuple[str, int]]:
    """``VARIANT:SEED=SETTING`` items -> {setting: (variant, seed)}."""
    out = {}
    for it in items:
        m = re.fullmatch(r"(?P<variant>[a-z_]+):(?P<seed>\d+)=(?P<setting>\S+)", it)
        if not m:
            raise ValueError(f"--row {it!r}: expected VARIANT:SEED=SETTING, e.g. full:1=my_full_run_seed1")
        out[m["setting"]] = (m["variant"], int(m["seed"]))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rows", type=Path, default=Path("benchmarks/recorded/generalization.csv"))
    ap.add_argument("--prefix", required=True, help="the runs' setting names up to the variant")
    ap.add_argument("--category", default="car")
    ap.add_argument("--row", nargs="*", default=[], metavar="VARIANT:SEED=SETTING",
                    help="a row the prefix does not name, e.g. a full run scored under another setting name")
    ap.add_argument("--level", type=float, default=0.90, help="two-sided level of the interval")
    ap.add_argument("--metrics", choices=("errors", "rank"), default="errors",
                    help="errors: the errors and the AP of the confidences; rank: the confidences' rank "
                    "correlation with the errors (rho), a family of its own")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/ablation_seeds.csv"))
    a = ap.parse_args(argv)
    if not a.rows.exists():
        sys.exit(f"{a.rows}: no such file; give the bench's CSV (benchmarks/learn_bench.sh writes it) with --rows")
    try:
        extra = parse_extra(a.row)
    except ValueError as e:
        ap.error(str(e))
    with a.rows.open(newline="") as f:
        metrics = METRICS if a.metrics == "errors" else RANK_METRICS
        table = seed_table(list(csv.DictReader(f)), a.prefix, a.category, extra, metrics)
    if "full" not in table:
        sys.exit(f"{a.rows}: no VpDR-Net rows named {a.prefix}full_seed<n> for {a.category}; check --prefix")
    out = []
    for v, name in VARIANTS.items():
        for k in metrics:
            if v not in table or k not in table[v] or k not in table["full"]:
                continue
            c = compare_over_seeds(table[v][k], table["full"][k], lower_is_better=metrics[k], level=a.level)
            out.append({"category": a.category, "prefix": a.prefix, "ablation": name, "metric": k,
                        "lower_is_better": metrics[k], **c})
    add_bh_q(out, "p_worse", "q_worse")  # q over this call's rows
    for c in out:
        print(f"{c['ablation']:8s} {c['metric']:30s} n={c['n_seeds']} full {c['reference_mean']:6.2f} {c['ablation']} "
              f"{c['variant_mean']:6.2f} diff {c['mean_diff']:+6.2f} [{c['diff_lo']:+.2f}, {c['diff_hi']:+.2f}] "
              f"p {c['p_worse']:.3f} (q {c['q_worse']:.3f}, Welch {c['p_worse_welch']:.3f}) worse on {c['n_worse']}: "
              f"{c['verdict']}")
    write_csv(a.out, out)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
