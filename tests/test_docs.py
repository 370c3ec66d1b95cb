"""The README a new user reads (issue #23): at most 200 lines, every command in it valid as
written, every link to an existing page, and the generated methods page current."""
import re
import shlex
from pathlib import Path

import pytest

from confbench.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _commands():
    """Every `confbench ...` command of the README's bash blocks (continuations joined)."""
    out = []
    for block in re.findall(r"```bash\n(.*?)```", README, flags=re.S):
        text = block.replace("\\\n", " ")
        for line in text.splitlines():
            line = line.split("  #")[0].strip()
            line = re.sub(r"^(\w+=\S+\s+)+", "", line)   # env assignments
            if line.startswith("confbench "):
                out.append(line)
    return out


def test_readme_is_short():
    assert len(README.splitlines()) <= 200


def test_readme_has_the_two_setup_commands_ci_runs():
    ci = (ROOT / ".ci" / "run").read_text()
    assert 'pip install -e ".[dev]" && confbench run' in README and "python -m pytest -q" in README
    assert "python -m pytest -q" in ci


@pytest.mark.parametrize("cmd", _commands())
def test_every_readme_command_parses(cmd):
    argv = shlex.split(cmd)[1:]
    args = build_parser().parse_args(argv)   # argparse exits (SystemExit) on an unknown flag or choice
    assert callable(args.func)


def test_readme_commands_were_found():
    cmds = _commands()
    assert len(cmds) >= 6 and any(c.startswith("confbench run --dataset kitti2015") for c in cmds)


def test_every_link_points_to_a_file():
    for link in re.findall(r"\]\(([^)#]+)\)", README):
        if "://" not in link:
            assert (ROOT / link).exists(), link
    for page in (ROOT / "docs").glob("*.md"):
        for link in re.findall(r"\]\(([^)#]+)\)", page.read_text()):
            if "://" not in link:
                assert (page.parent / link).exists() or (ROOT / link).exists(), (page.name, link)


def test_methods_page_is_generated_from_the_registry():
    from confbench.report.methods_page import methods_markdown

    assert (ROOT / "docs" / "methods.md").read_text() == methods_markdown(), \
        "regenerate it: confbench methods --markdown > docs/methods.md"


def test_no_machine_history_in_user_facing_text():
    for path in [ROOT / "README.md", *(ROOT / "docs").glob("*.md"), ROOT / "results" / "reliability" / "README.md"]:
        text = path.read_text().lower()
        for phrase in ("six engineers", "calmer moment", "oversubscribed", "shared machine", "machine was shared",
                       "load average", "loaded machine", "machine load", "under load"):
            assert phrase not in text, (path.name, phrase)
