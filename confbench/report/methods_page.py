"""``docs/methods.md`` generated from the registry (``confbench methods --markdown``): every
built-in method by family with its inputs, orientation, parameters and provenance. A test checks
that the committed page equals this output."""
from __future__ import annotations

from typing import List

HEADER = ("# Methods\n\nGenerated from the registry by `confbench methods --markdown > docs/methods.md` "
          "(`tests/test_docs.py` checks it is current). Every method maps the run's inputs to a float32 (H, W) "
          "confidence map; \"lower = more confident\" maps are negated before ranking. `auto`: run by "
          "`--methods auto`; the others are asked for by name.\n")


def _cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ").strip()


def _params(defaults) -> str:
    return ", ".join(f"`{k}={v!r}`" for k, v in defaults.items()) or "-"


def methods_markdown() -> str:
    """The page's text: built-in methods only (plugins vary per installation)."""
    from ..methods import METHODS, method_names
    from ..methods.base import FAMILIES

    recs = [METHODS.get(n) for n in method_names()]
    from ..methods.pandora_measures import _NOTE as PANDORA_NOTE, PANDORA_MEASURES

    recs = [r for r in recs if r.module.startswith("confbench.") and not r.name.startswith("_")
            and r.name not in PANDORA_MEASURES]  # registered only with the [pandora] extra: listed below
    parts: List[str] = [HEADER]
    for fam in FAMILIES:
        rows = [r for r in recs if r.family == fam]
        if not rows:
            continue
        parts.append(f"\n## {fam} ({len(rows)})\n")
        parts.append("| method | needs | orientation | parameters (defaults) | auto | description | provenance |")
        parts.append("|---|---|---|---|---|---|---|")
        for r in rows:
            needs = ", ".join(sorted(r.needs)) + (f" (+ optional {', '.join(sorted(r.optional_needs))})"
                                                  if r.optional_needs else "")
            orient = "higher = more confident" if r.higher_is_better else "lower = more confident"
            parts.append(f"| `{r.name}` | {_cell(needs)} | {orient} | {_cell(_params(r.defaults))} | "
                         f"{'yes' if r.auto else 'no'} | {_cell(r.description)} | {_cell(r.provenance)} |")
    parts.append(f"\nWith the `[pandora]` extra also ({'cost-volume'}, asked for by name): "
                 f"{', '.join(f'`{n}`' for n in PANDORA_MEASURES)} — {PANDORA_NOTE}.")
    return "\n".join(parts) + "\n"
