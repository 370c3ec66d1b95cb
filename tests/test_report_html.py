"""`confbench report RUN`: the page is static and self-contained, headline first and provenance
last, every number it prints equals summary.csv / per_frame.csv / statistics.json at its printed
decimals, and it renders in a real headless Chromium at 1400 px without horizontal scrolling
(every block opened), every image decoded. .ci/run installs Debian's chromium, so in CI (CI=true)
a missing browser is a failure; on a developer machine without it the Chromium part skips,
saying how to install it. The committed example's page (results/shared-samples) is checked too."""
import os
import re
import shutil
import subprocess
from pathlib import Path

import pandas as pd
import pytest
from helpers.report_dom import check_numbers, parse

from confbench.cli import main
from confbench.errors import ConfigError

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--no-first-run",
         "--disable-component-update", "--disable-sync", "--hide-scrollbars"]
SHARED = Path(__file__).resolve().parents[1] / "results" / "shared-samples"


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
    srcs = re.findall(r'<img[^>]* src="([^"]+)"', page)
    assert srcs and all(re.match(r"data:image/(png|jpeg);base64,", s) for s in srcs)
    assert "http://" not in page and "https://" not in page and "<link" not in page
    assert "Table II" in page and "Table III" in page
    assert "SIMULATED" in page.upper()            # the simulated prior is stated
    assert str(out.resolve()) not in page          # no absolute path of this machine


def test_every_number_equals_the_results_folder(report):
    out, page = report
    counts = check_numbers(page, out)
    # Table II, dot-plot-free tables and legends from summary.csv; 2 frames x (3 methods + optimal)
    assert counts["summary"] >= 20 and counts["per_frame"] == 2 * 4
    assert counts["ci"] >= 4 and counts["pf-median"] == 3 * 2   # Table III: all frames + the one dataset
    assert "AUCs with 2 decimals" in page                       # the stated precision


def test_headline_first_provenance_last_and_collapsed(report):
    _, page = report
    at = [page.index(s) for s in ('id="table2-headline"', 'id="dots"', 'id="ranking"', 'id="roc"', 'id="maps"',
                                  'id="all-methods"', 'id="table3"', 'id="provenance"')]
    assert at == sorted(at)
    prov = page[page.index('id="provenance"'):]
    assert '<details class="prov-all">' in prov    # collapsed (no "open")
    for key in ("Protocol", "git revision", "Versions", "Machine", "Inputs", "Overrides", "SIMULATED"):
        assert key in prov, key
    body = page[page.index("<body>"):page.index("<script>")]
    assert '{"' not in body and "{&quot;" not in body      # key/value lists, no JSON dumps


def _panels(page):
    root = parse(page)
    return [n for n in root.walk() if n.tag == "figure" and "data-inp" in n.attrs and n.key("class") == "panel"]


def test_roc_panels_draw_the_best_ddcv_and_optimum_by_default(report):
    out, page = report
    sm = pd.read_csv(out / "summary.csv")
    panels = _panels(page)
    assert len(panels) == 1
    shown = {g.attrs["data-m"] for g in panels[0].walk() if g.tag == "g" and g.attrs.get("class") == "curve"
             and "display:none" not in g.attrs.get("style", "")}
    ranked = sm[sm.method != "optimal"].sort_values("auc").method.tolist()
    assert shown == set(ranked[:3]) | {"ddcv", "optimal"}
    boxes = re.findall(r'class="roc-m" value="([^"]+)"', page)
    assert sorted(boxes) == sorted(set(sm.method))           # every method switchable


def test_plot_methods_option_sets_the_drawn_curves(report, tmp_path):
    out, _ = report
    dest = tmp_path / "page.html"
    assert main(["report", str(out), "--out", str(dest), "--plot-methods", "med"]) == 0
    page = dest.read_text()
    drawn = {g.attrs["data-m"] for g in _panels(page)[0].walk() if g.attrs.get("class") == "curve"
             and g.tag == "g" and "display:none" not in g.attrs.get("style", "")}
    assert drawn == {"med", "optimal"}


def test_wide_tables_have_methods_as_rows(report):
    out, page = report
    from confbench.report.html_tables import WIDE_COLUMNS

    root = parse(page)
    wide = [n for n in root.walk() if n.tag == "table" and n.attrs.get("id", "").startswith("wide-")]
    assert wide
    for t in wide:
        rows = [n.attrs.get("data-m") for n in t.walk() if n.tag == "tr" and "data-m" in n.attrs]
        assert sorted(rows) == sorted(["da", "med", "ddcv", "optimal"])
        assert sum(1 for n in t.walk() if n.tag == "th") <= 2 + WIDE_COLUMNS
        assert "sortable" in t.attrs["class"]


def test_figures_and_page_share_one_colour_blind_safe_style(report):
    out, _ = report
    from confbench.report.plots import method_colours
    from confbench.report.style import PALETTE, method_styles
    from confbench.results import read_results

    meta, _, sm, _ = read_results(out)
    styles = method_styles(meta, list(sm.method))
    assert method_colours(meta, list(sm.method)) == {m: s.colour for m, s in styles.items()}
    assert {s.colour for m, s in styles.items() if m != "optimal"} <= set(PALETTE)
    assert styles["ddcv"].dash == "" and styles["da"].dash == styles["med"].dash != ""   # one style per family


def test_stale_statistics_are_refused_naming_the_fix(report, tmp_path):
    out, _ = report
    from confbench.report.html import build_report

    copy = tmp_path / "copy"
    shutil.copytree(out, copy, ignore=shutil.ignore_patterns("tasks", "maps"))
    sm = pd.read_csv(copy / "summary.csv")
    sm.loc[0, "auc"] += 1
    sm.to_csv(copy / "summary.csv", index=False)
    with pytest.raises(ConfigError, match="confbench summarize"):
        build_report(copy)


def test_committed_example_page_is_small_and_equals_its_folder():
    page_path = SHARED / "report.html"
    assert page_path.stat().st_size <= 4 * 2 ** 20
    page = page_path.read_text()
    counts = check_numbers(page, SHARED)
    assert counts["summary"] >= 300 and counts["per_frame"] >= 300


def _chrome(args, tmp_path):
    return subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={tmp_path / 'profile'}", *args],
                          capture_output=True, text=True, timeout=180)


def _need_chromium():
    if CHROMIUM is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is missing in CI: .ci/run installs it (apt-get install chromium)")
        pytest.skip("chromium not installed (apt-get install chromium; .ci/run does)")


def test_page_renders_in_headless_chromium_at_1400px(report, tmp_path):
    _need_chromium()
    out, page = report
    url = (out / "report.html").resolve().as_uri()
    dom = _chrome(["--window-size=1400,1000", "--virtual-time-budget=10000", "--dump-dom", url + "#open-all"],
                  tmp_path).stdout
    body = re.search(r"<body[^>]*>", dom).group(0)
    val = lambda k: int(re.search(rf'data-{k}="(\d+)"', body).group(1))  # noqa: E731
    assert val("client-width") == 1400
    assert val("scroll-width") <= 1400 and val("overflow") == 0     # no horizontal scroll, nothing sticks out
    assert val("images") >= 5 and val("images-ok") == val("images")   # the saved frame's maps, all decoded
    counts = check_numbers(dom, out)                                 # the rendered DOM's numbers
    assert counts["summary"] >= 20 and counts["per_frame"] == 8
    shot = tmp_path / "shot.png"
    _chrome(["--window-size=1400,2000", f"--screenshot={shot}", url], tmp_path)
    import matplotlib.image as mpimg

    img = mpimg.imread(shot)
    assert img.shape[0] >= 1000 and img.shape[1] == 1400
    gray = img[..., :3].mean(axis=2)
    assert gray.std() > 0.05 and (gray < 0.5).mean() > 0.005   # not blank: text and figures drawn


def test_committed_example_renders_at_1400px_without_scrolling(tmp_path):
    _need_chromium()
    dom = _chrome(["--window-size=1400,1000", "--virtual-time-budget=15000", "--dump-dom",
                   (SHARED / "report.html").resolve().as_uri() + "#open-all"], tmp_path).stdout
    body = re.search(r"<body[^>]*>", dom).group(0)
    val = lambda k: int(re.search(rf'data-{k}="(\d+)"', body).group(1))  # noqa: E731
    assert val("scroll-width") <= 1400 and val("overflow") == 0
    assert val("images-ok") == val("images")


#: appended to a copy of the page by the test below: clicks a header, toggles the ROC checkboxes
_PROBE = """<script>window.addEventListener('load',()=>setTimeout(()=>{const d=document.body.dataset;
const t=document.getElementById('wide-auc-0');t.tHead.rows[0].cells[2].click();
d.sorted=[...t.tBodies[0].rows].map(r=>r.cells[2].textContent.trim()).join('|');
const shown=m=>document.querySelector('figure.panel g.curve[data-m="'+m+'"]').style.display===''?'1':'0';
const top=document.getElementById('roc-top');top.checked=false;top.dispatchEvent(new Event('change'));
d.afterTop=shown('med')+shown('ddcv');const box=document.querySelector('input.roc-m[value="med"]');
box.checked=true;box.dispatchEvent(new Event('change'));d.afterBox=shown('med');},0));</script>"""


def test_sorting_and_roc_checkboxes_work_in_chromium(report, tmp_path):
    _need_chromium()
    out, page = report
    probe = tmp_path / "probe.html"
    probe.write_text(page.replace("</body>", _PROBE + "</body>"))
    dom = _chrome(["--window-size=1400,1000", "--virtual-time-budget=10000", "--dump-dom", probe.as_uri()],
                  tmp_path).stdout
    body = re.search(r"<body[^>]*>", dom).group(0)
    attr = lambda k: re.search(rf'data-{k}="([^"]*)"', body).group(1)  # noqa: E731
    vals = [float(v) for v in attr("sorted").split("|") if v != "-"]
    assert len(vals) == 4 and vals == sorted(vals)       # a header click sorts numerically
    assert attr("after-top") == "01"                     # "best 3" off: med hidden, DDCV stays
    assert attr("after-box") == "1"                      # its checkbox draws it


def test_page_without_statistics_says_how_to_get_them(report, tmp_path):
    out, _ = report
    from confbench.report.html import build_report

    copy = tmp_path / "nostats"
    shutil.copytree(out, copy, ignore=shutil.ignore_patterns("tasks", "maps", "statistics.json"))
    page = build_report(copy)
    assert "confbench summarize" in page and 'data-src="ci"' not in page
    counts = check_numbers(page, copy)
    assert counts["summary"] >= 20 and "ci" not in counts
