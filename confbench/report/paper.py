"""The DDCV paper's published Tables II and III, as data (``confbench/data/paper_*.csv``).

* ``paper_table2.csv``: dataset, input network, input EPE, method, AUC x100 (the paper's Table II);
* ``paper_table3.csv``: method, ms per megapixel, device (Table III, RTX 4090);
* ``paper_mapping.csv``: which confbench method / dataset adapter / input stands for which paper
  entry (empty = none: e.g. ``sednet-head``, trained here, is NOT the paper's SEDNet, and the
  ``middlebury-legacy`` 2001-2006 scenes are not the paper's MiddEval3 set).

These numbers were computed by the paper's authors on data and weights that confbench does not
have. They are only ever shown beside computed numbers and always labelled "paper", never as
confbench's own results.
"""
from __future__ import annotations

import csv
from functools import lru_cache
from pathlib import Path
from typing import Dict, Optional, Tuple

PAPER_CITATION = ("C.-W. Liu et al., Integrating Disparity Confidence Estimation into Relative Depth "
                  "Prior-Guided Unsupervised Stereo Matching, IEEE TCSVT")
TABLE3_DEVICE = "NVIDIA RTX 4090 (paper)"
_DATA = Path(__file__).resolve().parents[1] / "data"


def _rows(name: str):
    with open(_DATA / name, newline="") as f:
        return list(csv.DictReader(line for line in f if not line.startswith("#")))


@lru_cache(maxsize=None)
def _table2() -> Tuple[list, Dict[Tuple[str, str], tuple]]:
    methods, table = [], {}
    for r in _rows("paper_table2.csv"):
        key = (r["dataset"], r["input"])
        epe, aucs, opt = table.get(key, (float(r["input_epe"]), {}, None))
        if r["method"] == "optimal":
            opt = float(r["auc_x100"])
        else:
            aucs[r["method"]] = float(r["auc_x100"])
            if r["method"] not in methods:
                methods.append(r["method"])
        table[key] = (epe, aucs, opt)
    return methods, table


@lru_cache(maxsize=None)
def _mapping() -> Dict[Tuple[str, str], str]:
    return {(r["kind"], r["confbench_name"]): r["paper_entry"] for r in _rows("paper_mapping.csv")}


TABLE2_METHODS = _table2()[0]
#: (dataset, input network) -> (input EPE, {method: AUC x100}, optimal)
TABLE2 = _table2()[1]
#: Table III, ms per megapixel on an RTX 4090
TABLE3 = {r["method"]: float(r["ms_per_mp"]) for r in _rows("paper_table3.csv")}
#: confbench method name -> paper column (only methods that ARE the paper's entry)
METHOD_TO_PAPER = {k[1]: v for k, v in _mapping().items() if k[0] == "method" and v}


def paper_method(name: str) -> Optional[str]:
    """The paper column a confbench method (registry name) stands for, or None."""
    return METHOD_TO_PAPER.get(name)


def paper_dataset(label: str, adapter: Optional[str] = None) -> Optional[str]:
    """The paper's dataset (KITTI / Middlebury / ETH3D) of a dataset, or None.

    With the adapter name (run.json config) the mapping file decides (``middlebury-legacy`` and
    ``folder`` datasets have none); without it, only labels naming the adapter exactly are mapped."""
    m = _mapping()
    if adapter is not None:
        return m.get(("dataset", adapter)) or None
    return m.get(("dataset", label.lower())) or None


def paper_input(label: str) -> Optional[str]:
    """The paper's input network an input name stands for (substring of the mapping's names)."""
    l = label.lower().replace("_", "-").replace("-", "")
    for (kind, name), entry in _mapping().items():
        if kind == "input" and entry and name.replace("-", "") in l:
            return entry
    return None
