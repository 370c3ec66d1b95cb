"""The committed example (results/shared-samples) is one consistent run: its tables are what the
renderers make of its own files today, its run.json names a real commit without "+dirty", and the
weight checksums its README gives are the ones run.json recorded. A stale or hand-edited table
fails here."""
import json
import re
from pathlib import Path

import pytest

from confbench.report.paper_table import render_paper_table
from confbench.report.tables import write_tables
from confbench.results import read_results, read_statistics

ROOT = Path(__file__).resolve().parents[1]
FOLDER = ROOT / "results" / "shared-samples"


def rendered_tables(folder: Path, dest: Path) -> dict:
    """Every table file the regeneration script writes, rendered again into ``dest``."""
    write_tables(folder, dest=dest)
    write_tables(folder, compare_paper=True, dest=dest)
    meta, _, sm, _ = read_results(folder)
    stats = read_statistics(folder)
    for fmt in ("md", "tex"):
        (dest / f"table2_paper.{fmt}").write_text(render_paper_table(meta, sm, stats, fmt=fmt))
    return {p.name: p.read_text() for p in sorted(dest.iterdir())}


def test_committed_tables_are_rendered_from_the_committed_files(tmp_path):
    again = rendered_tables(FOLDER, tmp_path)
    committed = {p.name: p.read_text() for p in sorted((FOLDER / "tables").iterdir())}
    assert sorted(committed) == sorted(again)
    stale = [name for name in committed if committed[name] != again[name]]
    assert not stale, f"stale committed tables (rerun benchmarks/regenerate_shared_samples.py): {stale}"


def test_the_cost_volume_folders_tables_are_rendered_from_its_files(tmp_path):
    """results/shared-samples/cost-volume (its own run; tables written by `confbench table ... --out`)."""
    folder = FOLDER / "cost-volume"
    write_tables(folder, dest=tmp_path)
    again = {p.name: p.read_text() for p in sorted(tmp_path.iterdir())}
    committed = {p.name: p.read_text() for p in sorted((folder / "tables").iterdir())}
    assert sorted(committed) == sorted(again)
    stale = [name for name in committed if committed[name] != again[name]]
    assert not stale, f"stale committed tables (rerun benchmarks/regenerate_shared_samples.py): {stale}"


def test_an_edited_table_is_caught(tmp_path):
    """The comparison above is a real one: one changed digit in a committed table differs."""
    again = rendered_tables(FOLDER, tmp_path / "a")
    text = (FOLDER / "tables" / "table2.md").read_text()
    edited = re.sub(r"\d", lambda m: str((int(m.group(0)) + 1) % 10), text, count=1)
    assert edited != text and edited != again["table2.md"]


def test_run_json_names_a_clean_commit():
    meta = json.loads((FOLDER / "run.json").read_text())
    git = meta.get("git") or ""
    assert re.fullmatch(r"[0-9a-f]{7,40}", git), f"run.json git = {git!r}: regenerate from a clean checkout"


def test_readme_checksums_are_run_jsons():
    meta = json.loads((FOLDER / "run.json").read_text())
    text = (FOLDER / "README.md").read_text()
    line = re.search(r"^Weights \(sha256 prefixes.*$", text, re.M)
    assert line, "README.md lacks its 'Weights (sha256 prefixes ...' line"
    pairs = dict(re.findall(r"`([a-z0-9-]+)` ([0-9a-f]{8})", line.group(0)))
    learned = {m for m, r in meta["methods"].items() if r.get("model_sha256")}
    assert set(pairs) == learned, (sorted(pairs), sorted(learned))
    for m, prefix in pairs.items():
        assert meta["methods"][m]["model_sha256"].startswith(prefix), (m, prefix)


@pytest.mark.parametrize("name", ["table2.md", "table2_paper.md"])
def test_the_ccnn_column_is_the_official_ccnn_and_sednet_is_empty(name):
    text = (FOLDER / "tables" / name).read_text()
    if name == "table2_paper.md":
        assert "CCNN = `ccnn-official`" in text and "SEDNet: - = no SEDNet uncertainty maps" in text
    else:
        assert "CCNN (official weights)" in text and "SEDNet head (trained here)" in text
