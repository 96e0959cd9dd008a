"""The paper's tables as CSV and figure 4 as PNG, from the per-category evaluation JSONs."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

AVP_COLUMNS = ["AVP_4", "AVP_8", "AVP_16", "AVP_24"]  # vpdr.metrics.pose.AVP_BINS
# accurate_R / accurate_C: the shares of accurate answers behind AP_eR / AP_eC, what a random
# ranking reaches on average (vpdr.evaluate.run.confidence_ap)
POSEST_COLUMNS = ["class", "test_set", "supervision", "method", "e_R", "e_C", "e_R_rel", "e_T_rel",
                  "AP_eR", "AP_eC", "accurate_R", "accurate_C", *AVP_COLUMNS, "n_images"]
ABLATION_COLUMNS = ["class", "test_set", "method", "e_R", "e_C", "e_R_rel", "e_T_rel", "AP_eR", "AP_eC",
                    "accurate_R", "accurate_C", *AVP_COLUMNS, "n_images"]
COMPLETION_COLUMNS = ["class", "test_set", "method", "mVIoU", "mD_pcl", "n_images"]
DEPTH_COLUMNS = ["class", "method", "ranking", "fraction", "rms"]


def _frame(rows, columns) -> pd.DataFrame:
    df = pd.DataFrame(rows)
    for c in columns:
        if c not in df:
            df[c] = pd.NA
    return df[columns]


def write_tables(json_files, posest, ablation, completion, depth, depth_png) -> dict[str, pd.DataFrame]:
    """Write the four CSV tables and the cumulative-RMS figure."""
    results = [json.loads(Path(f).read_text()) for f in json_files]
    tables = {
        "posest": _frame([r for x in results for r in x["posest"]], POSEST_COLUMNS),
        "ablation": _frame([r for x in results for r in x["ablation"]], ABLATION_COLUMNS),
        "completion": _frame([r for x in results for r in x["completion"]], COMPLETION_COLUMNS),
        "depth": _frame([r for x in results for r in x["depth"]], DEPTH_COLUMNS),
    }
    for key, path in (("posest", posest), ("ablation", ablation), ("completion", completion), ("depth", depth)):
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        tables[key].to_csv(path, index=False, float_format="%.4f")
    plot_depth_curves(tables["depth"], depth_png)
    return tables


def plot_depth_curves(df: pd.DataFrame, path) -> None:
    """Figure 4: cumulative RMS depth error, pixels ranked by GT depth (left), by confidence (right)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.5), sharey=True)
    for ax, ranking, title in ((axes[0], "gt_depth", "ranked by GT depth"),
                               (axes[1], "confidence", "ranked by confidence")):
        sub = df[df["ranking"] == ranking]
        for (cls, method), g in sub.groupby(["class", "method"]):
            ax.plot(g["fraction"], g["rms"], label=f"{method} ({cls})")
        ax.set_title(title)
        ax.set_xlabel("fraction of pixels")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("cumulative RMS depth error (m)")
    if len(df):
        axes[1].legend(fontsize=7)
    else:
        for ax in axes:
            ax.text(0.5, 0.5, "no RGBD category", ha="center", transform=ax.transAxes)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
