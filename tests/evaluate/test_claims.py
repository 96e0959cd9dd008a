"""The paper-claim checks (vpdr.evaluate.claims) on hand-made tables."""

from __future__ import annotations

import pandas as pd

from vpdr.evaluate.claims import check_claims, main


def _write(d, name, rows):
    pd.DataFrame(rows).to_csv(d / name, index=False)


def _tables(d):
    p = {"class": "car", "test_set": "heldout-sequences"}
    _write(d, "posest.csv", [{**p, "method": "VpDR-Net", "e_R": 20.0, "e_C": 0.5},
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
    assert v[("VpDR-Net completion beats retrieval", "mVIoU", "VpDR-Net", "Aubry et al. (retrieval)")] == "holds"
    assert v[("VpDR-Net completion beats retrieval", "mD_pcl", "VpDR-Net", "Aubry et al. (retrieval)")] == "holds"
    depth = "confident depth is more accurate (RMS at 0.10)"
    assert v[(depth, "rms", "VpDR-Net", "BerHu-Net")] == "holds"
    assert v[(depth, "rms", "VpDR-Net", "VpDR-Net-Rand")] == "fails"


def test_cli_writes_the_checks_and_rejects_a_missing_folder(tmp_path, capsys):
    _tables(tmp_path)
    assert main([str(tmp_path), "--out", str(tmp_path / "claims.csv")]) == 0
    out = pd.read_csv(tmp_path / "claims.csv")
    assert len(out) == 9 and set(out["verdict"]) == {"holds", "fails", "missing"}
    assert "5 hold, 3 fail, 1 missing" in capsys.readouterr().out
    assert main([str(tmp_path / "nope")]) == 2
    assert "not a folder" in capsys.readouterr().err
