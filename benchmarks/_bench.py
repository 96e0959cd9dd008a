"""Shared helpers of the benchmark scripts (timing and CSV output); imported as ``from _bench import ...``
when a benchmark runs as ``python benchmarks/<name>.py``."""

from __future__ import annotations

import csv
import time
from pathlib import Path

import numpy as np


def median_time(fn, repeats: int):
    """(median wall seconds over ``repeats`` calls of ``fn()``, the last call's return value)."""
    times, value = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        value = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), value


def cpu_name() -> str:
    """The CPU model (``/proc/cpuinfo``'s "model name", else ``platform.processor()``): results that
    differ between machines (COLMAP on hard input) are recorded with it."""
    import platform

    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def other_settings(path, setting: str, methods=None) -> list[dict]:
    """Rows of an existing CSV ``path`` that a rerun of ``setting`` does not replace (``--append``):
    those of other settings and, when ``methods`` is given, those of ``setting`` whose ``method``
    is not in it; [] when there is no file yet."""
    path = Path(path)
    if not path.exists():
        return []
    with path.open(newline="") as f:
        return [r for r in csv.DictReader(f)
                if r["setting"] != setting or (methods is not None and r["method"] not in methods)]


def write_csv(path, rows: list[dict], keys: list[str] | None = None) -> Path:
    """Write ``rows`` with columns ``keys`` (default: every key, in first-seen order)."""
    if keys is None:
        keys = []
        for r in rows:
            keys += [k for k in r if k not in keys]
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    return out


def add_bh_q(rows: list[dict], p_key: str, q_key: str) -> None:
    """Set ``row[q_key]`` to the Benjamini-Hochberg adjusted ``row[p_key]`` over the rows with a finite p
    (scipy; NaN for the others): many comparisons at once give about one in twenty p < 0.05 by chance."""
    from scipy import stats

    ok = [i for i, r in enumerate(rows) if np.isfinite(r[p_key])]
    q = stats.false_discovery_control([rows[i][p_key] for i in ok]) if ok else []
    for r in rows:
        r[q_key] = float("nan")
    for i, v in zip(ok, q, strict=True):
        rows[i][q_key] = float(v)
