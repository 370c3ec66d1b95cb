"""The README a new user reads (issue #23): at most 200 lines, every command in it valid as
written, every link to an existing page, and the generated methods page current."""
import re
import shlex
from pathlib import Path

import pytest

from confbench.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _commands(text: str = README):
    """Every `confbench ...` command of a page's bash blocks (continuations joined)."""
    out = []
    for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S):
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


DOC_COMMANDS = [(p.name, c) for p in sorted((ROOT / "docs").glob("*.md")) for c in _commands(p.read_text())]


@pytest.mark.parametrize("page, cmd", DOC_COMMANDS)
def test_every_documented_command_parses(page, cmd):
    """docs/*.md: every `confbench ...` of a bash block names real subcommands, flags and choices."""
    argv = shlex.split(cmd)[1:]
    args = build_parser().parse_args(argv)
    assert callable(args.func), (page, cmd)


def test_the_docs_have_commands_to_check():
    assert len(DOC_COMMANDS) >= 5 and {p for p, _ in DOC_COMMANDS} >= {"data.md"}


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


def _subparsers():
    import argparse

    p = build_parser()
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


def _mentions():
    """(page, subcommand, flag) of every `confbench SUB ... --flag` in README and docs/, code spans
    and bash blocks alike (placeholders such as RUN, N or ... are not flags and are left alone)."""
    out = []
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        text = page.read_text()
        spans = re.findall(r"`(confbench [^`\n]+)`", text) + _commands(text)
        for span in spans:
            words = span.split()
            if len(words) < 2:
                continue
            for w in words[2:]:
                if w.startswith("--"):
                    out.append((page.name, words[1], w.split("=")[0].rstrip(",.;:)")))
    return out


def test_every_documented_flag_exists():
    subs = _subparsers()
    mentions = _mentions()
    assert len(mentions) >= 30
    wrong = [m for m in mentions if m[1] in subs and m[2] not in subs[m[1]]._option_string_actions]
    unknown = sorted({m[1] for m in mentions if m[1] not in subs and not m[1].startswith(("-", "..."))})
    assert not wrong, f"documented flags that the CLI does not have: {wrong}"
    assert not unknown, f"documented subcommands that the CLI does not have: {unknown}"
