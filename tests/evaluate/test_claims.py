"""The paper-claim checks (vpdr.evaluate.claims) on hand-made tables."""

from __future__ import annotations

import pandas as pd
import pytest

from vpdr.evaluate.claims import check_claims, check_claims_over_seeds, main


def _write(d, name, rows):
    pd.DataFrame(rows).to_csv(d / name, index=False)


def _tables(d):
    p = {"class": "car", "test_set": "heldout-sequences"}
    # AP_eR above the share of accurate answers (a random ranking's AP), AP_eC below its share
    _write(d, "posest.csv", [{**p, "method": "VpDR-Net", "e_R": 20.0, "e_C": 0.5, "AP_eR": 0.9, "AP_eC": 0.5,
                              "accurate_R": 0.8, "accurate_C": 0.6},
                             {**p, "method": "VPNet + aligned", "e_R": 30.0, "e_C": 0.4}])
    _write(d, "ablation.csv", [{**p, "method": "VpDR-Net", "e_R": 20.0, "AP_eR": 0.6},
                               {**p, "method": "VpDR-Net-NoProb", "e_R": 25.0, "AP_eR": 0.3},
                               {**p, "method": "VpDR-Net-NoDepth", "e_R": 19.0, "AP_eR": 0.5}])
    _write(d, "completion.csv", [{**p, "method": "VpDR-Net", "mVIoU": 0.3, "mD_pcl": 0.1},
                                 {**p, "method": "Aubry et al. (retrieval)", "mVIoU": 0.2, "mD_pcl": 0.2}])
    _write(d, "depth.csv", [{"class": "chair", "method": m, "ranking": r, "fraction": f, "rms": v}
                            for m, base in (("VpDR-Net", 0.2), ("BerHu-Net", 0.5), ("VpDR-Net-Rand", 0.1))
                            for r in ("confidence", "gt_depth") for f, v in ((0.1, base), (0.5, 1.0))])


def test_each_ordering_is_judged_from_the_numbers(tmp_path):
    _tables(tmp_path)
    v = {(r["claim"], r["metric"], r["method"], r["baseline"]): r["verdict"] for r in check_claims(tmp_path)}
    assert v[("VpDR-Net beats VPNet + aligned", "e_R", "VpDR-Net", "VPNet + aligned")] == "holds"
    assert v[("VpDR-Net beats VPNet + aligned", "e_C", "VpDR-Net", "VPNet + aligned")] == "fails"
    assert v[("NoProb is worse than the full model", "e_R", "VpDR-Net-NoProb", "VpDR-Net")] == "holds"
    assert v[("NoDepth is worse than the full model", "e_R", "VpDR-Net-NoDepth", "VpDR-Net")] == "fails"
    assert v[("NoAug is worse than the full model", "e_R", "VpDR-Net-NoAug", "VpDR-Net")] == "missing"
    # AP is higher-is-better: a lower AP than the full model's is the ablation being worse
    assert v[("NoProb is worse than the full model", "AP_eR", "VpDR-Net-NoProb", "VpDR-Net")] == "holds"
    assert v[("NoDepth is worse than the full model", "AP_eR", "VpDR-Net-NoDepth", "VpDR-Net")] == "holds"
    ranks = "VpDR-Net's confidence ranks its answers"
    assert v[(ranks, "AP_eR", "VpDR-Net", "random ranking")] == "holds"
    assert v[(ranks, "AP_eC", "VpDR-Net", "random ranking")] == "fails"
    assert v[("VpDR-Net completion beats retrieval", "mVIoU", "VpDR-Net", "Aubry et al. (retrieval)")] == "holds"
    assert v[("VpDR-Net completion beats retrieval", "mD_pcl", "VpDR-Net", "Aubry et al. (retrieval)")] == "holds"
    depth = "confident depth is more accurate (RMS at 0.10)"
    assert v[(depth, "rms", "VpDR-Net", "BerHu-Net")] == "holds"
    assert v[(depth, "rms", "VpDR-Net", "VpDR-Net-Rand")] == "fails"


def test_equal_numbers_are_a_tie_not_a_failure(tmp_path, capsys):
    # no answer accurate: AP and the share of accurate answers are both 0, and NoProb's e_R equals
    # the full model's; neither side of either ordering is shown
    p = {"class": "car", "test_set": "single-image"}
    _write(tmp_path, "posest.csv", [{**p, "method": "VpDR-Net", "e_R": 150.0, "e_C": 2.0, "AP_eR": 0.0,
                                     "AP_eC": 0.1, "accurate_R": 0.0, "accurate_C": 0.05}])
    _write(tmp_path, "ablation.csv", [{**p, "method": "VpDR-Net", "e_R": 150.0},
                                      {**p, "method": "VpDR-Net-NoProb", "e_R": 150.0}])
    v = {(r["claim"], r["metric"], r["method"]): r["verdict"] for r in check_claims(tmp_path)}
    assert v[("VpDR-Net's confidence ranks its answers", "AP_eR", "VpDR-Net")] == "tie"
    assert v[("VpDR-Net's confidence ranks its answers", "AP_eC", "VpDR-Net")] == "holds"
    assert v[("NoProb is worse than the full model", "e_R", "VpDR-Net-NoProb")] == "tie"
    assert main([str(tmp_path)]) == 0
    assert "1 hold, 0 fail, 2 tied" in capsys.readouterr().out
    # over runs a tie is a difference of 0 on that run, not a missing number
    for k, e in enumerate((150.0, 151.0, 152.0)):
        d = tmp_path / f"run{k}"
        d.mkdir()
        _write(d, "ablation.csv", [{**p, "method": "VpDR-Net", "e_R": e},
                                   {**p, "method": "VpDR-Net-NoProb", "e_R": e + (0.0 if k == 0 else 1.0)}])
    r = check_claims_over_seeds([tmp_path / f"run{k}" for k in range(3)])[0]
    assert r["n_runs"] == 3 and r["n_holds"] == 2 and r["mean_diff"] == pytest.approx(2 / 3)


def test_cli_writes_the_checks_and_rejects_a_missing_folder(tmp_path, capsys):
    _tables(tmp_path)
    assert main([str(tmp_path), "--out", str(tmp_path / "claims.csv")]) == 0
    out = pd.read_csv(tmp_path / "claims.csv")
    assert len(out) == 14 and set(out["verdict"]) == {"holds", "fails", "missing"}
    assert "8 hold, 4 fail, 0 tied, 2 missing" in capsys.readouterr().out
    assert main([str(tmp_path / "nope")]) == 2
    assert "not a folder" in capsys.readouterr().err


def _seed_tables(d, e_full, e_noprob, e_nodepth, e_C_ours):
    d.mkdir()
    p = {"class": "car", "test_set": "heldout-sequences"}
    _write(d, "posest.csv", [{**p, "method": "VpDR-Net", "e_R": e_full, "e_C": e_C_ours},
                             {**p, "method": "VPNet + aligned", "e_R": e_full + 1.0, "e_C": 0.4}])
    _write(d, "ablation.csv", [{**p, "method": "VpDR-Net", "e_R": e_full},
                               {**p, "method": "VpDR-Net-NoProb", "e_R": e_noprob},
                               {**p, "method": "VpDR-Net-NoDepth", "e_R": e_nodepth}])
    return d


def test_claims_over_seeds_are_judged_on_the_per_run_differences(tmp_path, capsys):
    # seeds 10-30 deg apart; NoProb 3 deg worse on each (+-0.5): told apart only because it is paired;
    # NoDepth worse on one run, better on two; VpDR-Net's e_C above VPNet + aligned's on every run
    runs = [_seed_tables(tmp_path / f"s{k}", *v) for k, v in enumerate(
        [(10.0, 13.0, 15.0, 0.5), (30.0, 33.5, 28.0, 0.55), (20.0, 22.6, 19.0, 0.52)])]
    v = {(r["claim"], r["metric"]): r for r in check_claims_over_seeds(runs)}
    r = v[("NoProb is worse than the full model", "e_R")]
    assert r["verdict"] == "holds" and r["n_runs"] == 3 and r["n_holds"] == 3
    assert r["mean_diff"] == pytest.approx(3.0333, abs=1e-3) and r["diff_lo"] > 0 and r["p_holds"] < 0.01
    assert v[("NoDepth is worse than the full model", "e_R")]["verdict"] == "not told apart"
    # e_R: VpDR-Net exactly 1 deg better on every run; e_C worse on every run
    assert v[("VpDR-Net beats VPNet + aligned", "e_R")]["verdict"] == "holds"
    assert v[("VpDR-Net beats VPNet + aligned", "e_C")]["verdict"] == "fails"
    assert v[("NoAug is worse than the full model", "e_R")]["verdict"] == "missing"
    assert main([str(p) for p in runs] + ["--out", str(tmp_path / "claims.csv")]) == 0
    assert "2 hold, 1 fail, 1 not told apart, 1 missing" in capsys.readouterr().out
    assert len(pd.read_csv(tmp_path / "claims.csv")) == 5


def test_the_confidence_claims_over_seeds(tmp_path):
    # full's AP_eR 0.05-0.07 above its share of accurate answers on every run; NoProb's AP (random
    # scores) 0.04-0.08 below full's: both told apart although the runs' APs differ by more
    runs = []
    for k, (ap, share, ap_noprob) in enumerate([(0.95, 0.90, 0.89), (0.80, 0.74, 0.74), (0.62, 0.55, 0.58)]):
        d = tmp_path / f"s{k}"
        d.mkdir()
        p = {"class": "car", "test_set": "heldout-sequences"}
        _write(d, "posest.csv", [{**p, "method": "VpDR-Net", "e_R": 10.0, "e_C": 0.5, "AP_eR": ap, "AP_eC": 0.5,
                                  "accurate_R": share, "accurate_C": 0.5}])
        _write(d, "ablation.csv", [{**p, "method": "VpDR-Net", "e_R": 10.0, "AP_eR": ap},
                                   {**p, "method": "VpDR-Net-NoProb", "e_R": 11.0 + k, "AP_eR": ap_noprob}])
        runs.append(d)
    v = {(r["claim"], r["metric"], r["method"]): r for r in check_claims_over_seeds(runs)}
    r = v[("VpDR-Net's confidence ranks its answers", "AP_eR", "VpDR-Net")]
    assert r["verdict"] == "holds" and r["n_holds"] == 3 and r["mean_diff"] == pytest.approx(0.06, abs=1e-9)
    # AP_eC equal to its share on every run: no ranking at all, and no spread to test it with
    assert v[("VpDR-Net's confidence ranks its answers", "AP_eC", "VpDR-Net")]["verdict"] != "holds"
    r = v[("NoProb is worse than the full model", "AP_eR", "VpDR-Net-NoProb")]
    assert r["verdict"] == "holds" and r["mean_diff"] == pytest.approx(-0.0533, abs=1e-3)
    assert v[("NoProb is worse than the full model", "e_R", "VpDR-Net-NoProb")]["verdict"] == "holds"
