"""`confbench report RUN`: the page is static and self-contained, and renders in a real headless
Chromium (DOM: tables, sortable per-frame table, every image decoded; screenshot not blank).
.ci/run installs Debian's chromium, so in CI (CI=true) a missing browser is a failure; on a
developer machine without it the Chromium part skips, saying how to install it."""
import os
import re
import shutil
import subprocess

import numpy as np
import pytest

from confbench.cli import main

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--no-first-run",
         "--disable-component-update", "--disable-sync"]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("rep") / "run"
    assert main(["run", "--dataset", "sample", "--limit", "2", "--inputs", "sgbm", "--methods", "da,med,ddcv",
                 "--reldepth", "simulated", "--out", str(out), "--quiet", "--no-plots"]) == 0
    assert main(["report", str(out)]) == 0
    return out, (out / "report.html").read_text()


def test_page_is_self_contained(report):
    out, page = report
    assert page.startswith("<!DOCTYPE html>")
    # no network and no local file references: every src is inline data
    srcs = re.findall(r'src="([^"]+)"', page)
    assert srcs and all(s.startswith("data:image/png;base64,") for s in srcs)
    assert "http://" not in page and "https://" not in page and "<link" not in page
    assert "Table II" in page and "Table III" in page and 'id="per-frame"' in page
    assert "SIMULATED" in page.upper()            # the simulated prior is stated
    assert str(out.resolve()) not in page          # no absolute path of this machine


def _chrome(args, tmp_path):
    return subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={tmp_path / 'profile'}", *args],
                          capture_output=True, text=True)


def test_page_renders_in_headless_chromium(report, tmp_path):
    if CHROMIUM is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is missing in CI: .ci/run installs it (apt-get install chromium)")
        pytest.skip("chromium not installed (apt-get install chromium; .ci/run does)")
    out, page = report
    url = (out / "report.html").resolve().as_uri()
    dom = _chrome(["--virtual-time-budget=10000", "--dump-dom", url], tmp_path).stdout
    body = re.search(r"<body[^>]*>", dom).group(0)
    n_img = int(re.search(r'data-images="(\d+)"', body).group(1))
    n_ok = int(re.search(r'data-images-ok="(\d+)"', body).group(1))
    assert n_img >= 2 and n_ok == n_img            # ROC + the map figure of each saved frame, all decoded
    assert dom.count("<table") >= 3 and "<td>" in dom
    rows = re.search(r'<table class="sortable" id="per-frame">.*?</table>', dom, re.S).group(0)
    assert rows.count("<tr>") >= 1 + 2 * 4         # header + 2 frames x (3 methods + optimal)
    shot = tmp_path / "shot.png"
    _chrome(["--window-size=1280,2000", f"--screenshot={shot}", url], tmp_path)
    import matplotlib.image as mpimg

    img = mpimg.imread(shot)
    assert img.shape[0] >= 1000 and img.shape[1] >= 1000
    gray = img[..., :3].mean(axis=2)
    assert gray.std() > 0.05 and (gray < 0.5).mean() > 0.005   # not blank: text and figures drawn
