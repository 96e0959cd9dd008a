"""The HTML report (`snakemake --report`) holds every table and figure with its caption, and opens in
headless Chromium.

It reads the session's toy DAG run (`toy_run`, tests/workflow/conftest.py) and writes the report
to a temporary folder (~10-20 s on top of that run).
"""

from __future__ import annotations

import base64
import re
import shutil
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))
ITEMS = {  # report item -> caption file
    "results/tables/posest.csv": "posest.rst",
    "results/tables/ablation.csv": "ablation.rst",
    "results/tables/completion.csv": "completion.rst",
    "results/tables/depth.csv": "depth.rst",
    "results/figures/depth_rms.png": "depth_rms.rst",
    "results/reconstruction/quality.csv": "quality.rst",
    "results/figures/viewpoints.png": "viewpoints.rst",
    "results/figures/depth_maps.png": "depth_maps.rst",
    "results/figures/completion.png": "completion_clouds.rst",
}
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def report(toy_run, tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "report.html"
    r = subprocess.run([SNAKEMAKE, "all", "-s", str(REPO / "Snakefile"), "--directory", str(toy_run),
                        "--report", str(out), "--configfile", str(REPO / "config.yaml")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    return out, out.read_text(), toy_run


def _first_words(rst: str, n=4) -> str:
    return " ".join(re.sub(r"``", "", rst).split()[:n])


@pytest.mark.slow
def test_report_embeds_every_table_and_figure_with_caption(report):
    _, html, run = report
    for item, caption in ITEMS.items():
        pattern = r'.*?"caption": "(.*?)", "mime_type".*?"data_uri": "([^"]+)"'
        m = re.search(re.escape(f'"{item}": {{') + pattern, html, re.S)
        assert m, f"{item} missing from the report"
        words = _first_words((REPO / "workflow" / "report" / caption).read_text())
        assert words in m.group(1), (item, words)
        # The embedded data are the file's bytes.
        data = base64.b64decode(m.group(2).split("base64,", 1)[1])
        assert data == (run / item).read_bytes(), item


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (apt-get install -y chromium)")
def test_report_opens_in_headless_chromium(report, tmp_path):
    path, _, _ = report
    png = tmp_path / "report.png"
    profile = tempfile.mkdtemp(dir=tmp_path)
    subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu",
                    "--disable-background-networking", "--no-first-run", f"--user-data-dir={profile}",
                    "--virtual-time-budget=8000",
                    f"--screenshot={png}", "--window-size=1280,900", path.as_uri()],
                   capture_output=True, timeout=120, check=True)
    head = png.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    assert struct.unpack(">II", head[16:24]) == (1280, 900)
    import cv2

    img = cv2.imread(str(png))
    # The rendered page (sidebar + rule graph), not a blank page: the report's grey sidebar
    # (about RGB 90, 96, 107) covers the left fifth and the rest is mostly white.
    sidebar = img[100:700, 20:230].reshape(-1, 3).mean(0)
    assert 70 < sidebar.mean() < 120, sidebar
    assert img[:, 300:].mean() > 200
    assert img.std() > 30
