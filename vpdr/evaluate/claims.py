"""The paper's claims checked on a run's tables (does this run reproduce the orderings?).

``python -m vpdr.evaluate.claims results/tables [--out claims.csv]`` prints one line per check and
writes them as CSV. The checks are the orderings the paper reports (tables 1-3, figure 4), per
class and test set:

- pose (table 1): VpDR-Net has lower e_R and lower e_C than "VPNet + aligned";
- ablation (table 3): each of NoProb, NoDepth, NoAug has higher e_R than the full model;
- completion (tables 2, A): VpDR-Net has higher mVIoU and lower mD_pcl than retrieval;
- depth (figure 4): over the most confident ``depth_fraction`` of the pixels, VpDR-Net's RMS
  error is below BerHu-Net's and below its own with random confidences (VpDR-Net-Rand).

Not checked: whether the confidences rank accuracy. NoProb's AP (random confidences) is its own
fraction of accurate predictions, not the full model's, so the tables cannot tell it; depth's
random-confidence rows (VpDR-Net-Rand) can, and are checked.

A check whose rows are missing (a method not run) is reported as ``missing``, not as a failure.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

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
    else:
        verdict = "holds" if (ours < other if lower_is_better else ours > other) else "fails"
    return {"claim": claim, "class": cls, "test_set": test_set, "metric": metric, "method": ours_name,
            "value": ours, "baseline": other_name, "baseline_value": other, "verdict": verdict}


def check_claims(tables_dir, depth_fraction: float = 0.1) -> list[dict]:
    """Every claim on the tables in ``tables_dir`` (posest, ablation, completion, depth .csv).

    Returns:
        rows: claim, class, test_set, metric, method, value, baseline, baseline_value, verdict
        (``holds`` / ``fails`` / ``missing``). Tables that are absent give no rows.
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
    if (d / "ablation.csv").exists():
        abl = pd.read_csv(d / "ablation.csv")
        for (c, s), _ in abl.groupby(["class", "test_set"]):
            w = {"class": c, "test_set": s}
            full = _value(abl, "VpDR-Net", "e_R", **w)
            for a in ABLATIONS:
                # the claim is about the ablation being worse: the full model is the "baseline" to beat
                rows.append(_row(f"{a} is worse than the full model", c, s, _value(abl, f"VpDR-Net-{a}", "e_R", **w),
                                 full, False, f"VpDR-Net-{a}", "VpDR-Net", "e_R"))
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="check the paper's claims on a run's results/tables")
    ap.add_argument("tables", type=Path, help="a run's results/tables folder")
    ap.add_argument("--out", type=Path, help="write the checks as CSV here")
    ap.add_argument("--depth-fraction", type=float, default=0.1)
    a = ap.parse_args(argv)
    if not a.tables.is_dir():
        print(f"{a.tables}: not a folder (expected a run's results/tables)", file=sys.stderr)
        return 2
    rows = check_claims(a.tables, a.depth_fraction)
    for r in rows:
        print(f"{r['verdict']:7s} {r['class']:8s} {r['test_set']:17s} {r['claim']}: {r['metric']} "
              f"{r['method']} {r['value']:.4g} vs {r['baseline']} {r['baseline_value']:.4g}")
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        pd.DataFrame(rows).to_csv(a.out, index=False)
    n = {v: sum(r["verdict"] == v for r in rows) for v in ("holds", "fails", "missing")}
    print(f"{n['holds']} hold, {n['fails']} fail, {n['missing']} missing")
    return 0


if __name__ == "__main__":
    sys.exit(main())
