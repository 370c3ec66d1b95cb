"""Every flag of every subcommand explains itself (issue #33): a help line, and where a flag has a
default other than None / False, the help states it (in words or by the formatter's "(default: ...)")."""
import argparse

from confbench.cli import build_parser


def _actions(parser, path=("confbench",)):
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, sp in a.choices.items():
                yield from _actions(sp, path + (name,))
        elif not isinstance(a, (argparse._HelpAction, argparse._VersionAction)):
            yield " ".join(path), parser, a


def test_every_flag_has_help_with_its_default():
    missing, no_default = [], []
    for where, parser, a in _actions(build_parser()):
        name = "/".join(a.option_strings) or a.dest
        if not a.help:
            missing.append(f"{where} {name}")
            continue
        shown = "default" in a.help.lower() or "%(default)" in a.help or \
            issubclass(parser.formatter_class, argparse.ArgumentDefaultsHelpFormatter)
        if a.default not in (None, False, argparse.SUPPRESS, []) and not a.required and not shown:
            no_default.append(f"{where} {name} (default {a.default!r})")
    assert not missing, "flags without help: " + "; ".join(missing)
    assert not no_default, "help that does not state the default: " + "; ".join(no_default)


def test_the_walk_sees_every_subcommand():
    wheres = {w for w, _, _ in _actions(build_parser())}
    for sub in ("run", "table", "plot", "compare", "report", "summarize", "methods", "datasets", "models",
                "predict", "prior-sweep", "train"):
        assert f"confbench {sub}" in wheres, sub


def test_methods_accepts_a_family_and_lists_one(capsys):
    from confbench.config.flags import expand_families
    from confbench.errors import ConfigError
    from confbench.methods import METHODS

    picked = expand_families(["ddcv", "family:hand-crafted"])
    assert picked[0] == "ddcv" and len(picked) == 16
    assert all(METHODS.get(m).family == "hand-crafted" for m in picked[1:])
    try:
        expand_families(["family:handcrafted"])
        raise AssertionError("accepted an unknown family")
    except ConfigError as exc:
        assert "did you mean 'family:hand-crafted'" in str(exc)
    from confbench.cli import main

    assert main(["methods", "--family", "prior-guided", "--brief"]) == 0
    assert capsys.readouterr().out.strip() == "prior-guided (2): ddcv, ddcv-ref"
