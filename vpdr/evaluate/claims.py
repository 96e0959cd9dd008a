"""The paper's claims checked on a run's tables (does this run reproduce the orderings?).

``python -m vpdr.evaluate.claims results/tables [--out claims.csv]`` prints one line per check and
writes them as CSV. The checks are the orderings the paper reports (tables 1-3, figure 4), per
class and test set:

- pose (table 1): VpDR-Net has lower e_R and lower e_C than "VPNet + aligned";
- confidence (table 1's AP columns): VpDR-Net's sigma_R / sigma_T rank its answers, i.e. its AP_eR /
  AP_eC is above the share of accurate answers (``accurate_R`` / ``accurate_C``, what a random
  ranking reaches on average), so that AP is not read for accuracy alone;
- ablation (table 3): each of NoProb, NoDepth, NoAug has higher e_R and e_C and lower AP_eR and
  AP_eC than the full model (NoProb ranked by random scores, as the paper scores it);
- completion (tables 2, A): VpDR-Net has higher mVIoU and lower mD_pcl than retrieval;
- depth (figure 4): over the most confident ``depth_fraction`` of the pixels, VpDR-Net's RMS
  error is below BerHu-Net's and below its own with random confidences (VpDR-Net-Rand).

An ablation's AP mixes how accurate it is with how well it ranks (NoProb's is its own share of
accurate answers on average); the confidence check above is the one that asks for ranking alone.

A check whose rows are missing (a method not run) is reported as ``missing``, not as a failure, and
one whose two numbers are equal as ``tie`` (e.g. both APs 0 where no answer is accurate): neither
side of the ordering is shown, so it is not counted as a failure either.

One run is one draw of the training seed, and two seeds of one setting can differ by as much as
the ablations do. Given several runs' tables (the same config with ``--config seed=N``, each in its
own ``--directory``), :func:`check_claims_over_seeds` pairs each check's two numbers by run and
judges it on their per-run differences (:func:`vpdr.evaluate.seeds.compare_over_seeds`): ``holds``
when the 90% Student-t interval of the mean difference lies wholly on the claim's side, ``fails``
when wholly on the other, else ``not told apart``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

from vpdr.evaluate.seeds import compare_over_seeds

ABLATIONS = ("NoProb", "NoDepth", "NoAug")


def _value(df: pd.DataFrame, method: str, col: str, **where) -> float:
    sel = df["method"] == method
    for k, v in where.items():
        sel &= df[k] == v
    r = df[sel]
    return float(r[col].iloc[0]) if len(r) else float("nan")


def _row(claim: str, cls: str, test_set: str, ours: float, other: float, lower_is_better: bool,
         ours_name: str, other_name: str, metric: str) -> dict:
    if pd.isna(ours) or pd.isna(other):
        verdict = "missing"
    elif ours == other:
        verdict = "tie"
    else:
        verdict = "holds" if (ours < other if lower_is_better else ours > other) else "fails"
    return {"claim": claim, "class": cls, "test_set": test_set, "metric": metric, "method": ours_name,
            "value": ours, "baseline": other_name, "baseline_value": other, "lower_is_better": lower_is_better,
            "verdict": verdict}


def check_claims(tables_dir, depth_fraction: float = 0.1) -> list[dict]:
    """Every claim on the tables in ``tables_dir`` (posest, ablation, completion, depth .csv).

    Returns:
        rows: claim, class, test_set, metric, method, value, baseline, baseline_value,
        lower_is_better (of ``value``: the claim holds when it is below ``baseline_value``), verdict
        (``holds`` / ``fails`` / ``tie`` / ``missing``). Tables that are absent give no rows.
    """
    d = Path(tables_dir)
    rows: list[dict] = []
    if (d / "posest.csv").exists():
        pos = pd.read_csv(d / "posest.csv")
        for (c, s), _ in pos.groupby(["class", "test_set"]):
            for col in ("e_R", "e_C"):
                rows.append(_row("VpDR-Net beats VPNet + aligned", c, s,
                                 _value(pos, "VpDR-Net", col, **{"class": c, "test_set": s}),
                                 _value(pos, "VPNet + aligned", col, **{"class": c, "test_set": s}),
                                 True, "VpDR-Net", "VPNet + aligned", col))
            for ap, share in (("AP_eR", "accurate_R"), ("AP_eC", "accurate_C")):
                if share in pos:  # tables written before the shares were recorded have no such check
                    rows.append(_row("VpDR-Net's confidence ranks its answers", c, s,
                                     _value(pos, "VpDR-Net", ap, **{"class": c, "test_set": s}),
                                     _value(pos, "VpDR-Net", share, **{"class": c, "test_set": s}),
                                     False, "VpDR-Net", "random ranking", ap))
    if (d / "ablation.csv").exists():
        abl = pd.read_csv(d / "ablation.csv")
        for (c, s), _ in abl.groupby(["class", "test_set"]):
            w = {"class": c, "test_set": s}
            for col, lower in (("e_R", True), ("e_C", True), ("AP_eR", False), ("AP_eC", False)):
                if col not in abl:
                    continue
                full = _value(abl, "VpDR-Net", col, **w)
                for a in ABLATIONS:
                    # the claim is about the ablation being worse: the full model is the "baseline" to beat
                    rows.append(_row(f"{a} is worse than the full model", c, s,
                                     _value(abl, f"VpDR-Net-{a}", col, **w), full, not lower, f"VpDR-Net-{a}",
                                     "VpDR-Net", col))
    if (d / "completion.csv").exists():
        com = pd.read_csv(d / "completion.csv")
        for (c, s), _ in com.groupby(["class", "test_set"]):
            w = {"class": c, "test_set": s}
            for col, lower in (("mVIoU", False), ("mD_pcl", True)):
                rows.append(_row("VpDR-Net completion beats retrieval", c, s, _value(com, "VpDR-Net", col, **w),
                                 _value(com, "Aubry et al. (retrieval)", col, **w), lower, "VpDR-Net",
                                 "Aubry et al. (retrieval)", col))
    if (d / "depth.csv").exists():
        dep = pd.read_csv(d / "depth.csv")
        dep = dep[dep["ranking"] == "confidence"]
        for c, g in dep.groupby("class"):
            # the RMS at the tabulated fraction nearest to depth_fraction
            f = g["fraction"].iloc[(g["fraction"] - depth_fraction).abs().argmin()]
            at = g[g["fraction"] == f]
            ours = _value(at, "VpDR-Net", "rms")
            for other in ("BerHu-Net", "VpDR-Net-Rand"):
                rows.append(_row(f"confident depth is more accurate (RMS at {f:.2f})", c, "heldout-sequences",
                                 ours, _value(at, other, "rms"), True, "VpDR-Net", other, "rms"))
    return rows


KEY = ("claim", "class", "test_set", "metric", "method", "baseline")


def check_claims_over_seeds(tables_dirs, depth_fraction: float = 0.1, level: float = 0.90) -> list[dict]:
    """Every claim over several runs' tables (one folder per training seed), paired by run.

    Args:
        tables_dirs: the runs' ``results/tables`` folders, each one seed of the same setting.
        level: two-sided level of the interval on the mean difference.

    Returns:
        rows: the keys of :func:`check_claims`, ``n_runs``, ``value`` / ``baseline_value`` (means over the
        runs), ``mean_diff`` (value - baseline), ``diff_lo`` / ``diff_hi``, ``p_holds`` (one-sided paired
        t-test of the claim), ``n_holds`` (runs on which it holds) and ``verdict``: ``holds`` /
        ``fails`` / ``not told apart`` / ``missing`` (fewer than two runs with both numbers).
    """
    per_run = [check_claims(d, depth_fraction) for d in tables_dirs]
    keys: list[tuple] = []
    vals: dict[tuple, tuple[dict, dict, bool]] = {}
    for k, rows in enumerate(per_run):
        for r in rows:
            key = tuple(r[c] for c in KEY)
            if key not in vals:
                keys.append(key)
                vals[key] = ({}, {}, bool(r["lower_is_better"]))
            if r["verdict"] != "missing":  # a tie is a difference of 0 on that run
                vals[key][0][k], vals[key][1][k] = r["value"], r["baseline_value"]
    out = []
    for key in keys:
        v, b, lower = vals[key]
        # "the variant is worse" with the direction flipped is "the claim holds"
        c = compare_over_seeds(v, b, lower_is_better=not lower, level=level)
        verdict = {"worse": "holds", "better": "fails", "not told apart": "not told apart"}.get(c["verdict"], "missing")
        out.append({**dict(zip(KEY, key, strict=True)), "n_runs": c["n_seeds"], "value": c["variant_mean"],
                    "baseline_value": c["reference_mean"], "lower_is_better": lower, "mean_diff": c["mean_diff"],
                    "diff_lo": c["diff_lo"], "diff_hi": c["diff_hi"], "p_holds": c["p_worse"],
                    "n_holds": c["n_worse"], "verdict": verdict})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="check the paper's claims on a run's results/tables")
    ap.add_argument("tables", type=Path, nargs="+", help="a run's results/tables folder; several: one per "
                    "training seed of the same config, each claim judged over them")
    ap.add_argument("--out", type=Path, help="write the checks as CSV here")
    ap.add_argument("--depth-fraction", type=float, default=0.1)
    a = ap.parse_args(argv)
    for t in a.tables:
        if not t.is_dir():
            print(f"{t}: not a folder (expected a run's results/tables)", file=sys.stderr)
            return 2
    if len(a.tables) == 1:
        rows = check_claims(a.tables[0], a.depth_fraction)
        for r in rows:
            print(f"{r['verdict']:7s} {r['class']:8s} {r['test_set']:17s} {r['claim']}: {r['metric']} "
                  f"{r['method']} {r['value']:.4g} vs {r['baseline']} {r['baseline_value']:.4g}")
    else:
        rows = check_claims_over_seeds(a.tables, a.depth_fraction)
        for r in rows:
            print(f"{r['verdict']:14s} {r['class']:8s} {r['test_set']:17s} {r['claim']}: {r['metric']} "
                  f"{r['method']} {r['value']:.4g} vs {r['baseline']} {r['baseline_value']:.4g} over {r['n_runs']} "
                  f"runs, difference {r['mean_diff']:+.3g} [{r['diff_lo']:+.3g}, {r['diff_hi']:+.3g}], "
                  f"p {r['p_holds']:.3g}")
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        pd.DataFrame(rows).to_csv(a.out, index=False)
    one = len(a.tables) == 1
    verdicts = ("holds", "fails", "tie", "missing") if one else ("holds", "fails", "not told apart", "missing")
    n = {v: sum(r["verdict"] == v for r in rows) for v in verdicts}
    names = {"holds": "hold", "fails": "fail", "tie": "tied"}
    print(", ".join(f"{n[v]} {names.get(v, v)}" for v in verdicts))
    return 0


if __name__ == "__main__":
    sys.exit(main())
