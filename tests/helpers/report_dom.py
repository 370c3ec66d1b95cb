"""Read the numbers of a ``confbench report`` page back and check them against the results folder.

Every printed number of the page sits in an element with ``data-col`` (see
confbench/report/html_base.py): this parses the HTML (the file, or Chromium's ``--dump-dom``),
resolves each such element's keys from it and its ancestors, and compares the printed text with
summary.csv / per_frame.csv / statistics.json at the printed number of decimals. Table cells may
hold no other decimal number (integers such as ranks and frame counts are allowed).
"""
import math
import re
from html.parser import HTMLParser
from pathlib import Path

import pandas as pd

NUM = re.compile(r"-?\d+(?:\.\d+)?")
VOID = {"br", "img", "meta", "input", "hr", "link", "source", "wbr", "col", "area", "base", "embed", "param",
        "track"}
KEYS = ("data-ds", "data-inp", "data-m", "data-frame", "data-src", "data-mul")


class Node:
    def __init__(self, tag, attrs, parent):
        self.tag, self.attrs, self.parent, self.children = tag, dict(attrs), parent, []

    def text(self):
        return "".join(c if isinstance(c, str) else c.text() for c in self.children)

    def walk(self):
        yield self
        for c in self.children:
            if isinstance(c, Node):
                yield from c.walk()

    def key(self, name):
        n = self
        while n is not None:
            if name in n.attrs:
                return n.attrs[name]
            n = n.parent
        return None


class _Parser(HTMLParser):
    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.root = Node("root", {}, None)
        self.cur = self.root

    def handle_starttag(self, tag, attrs):
        n = Node(tag, attrs, self.cur)
        self.cur.children.append(n)
        if tag not in VOID:
            self.cur = n

    def handle_startendtag(self, tag, attrs):
        self.cur.children.append(Node(tag, attrs, self.cur))

    def handle_endtag(self, tag):
        n = self.cur
        while n is not None and n.tag != tag:
            n = n.parent
        if n is not None and n.parent is not None:
            self.cur = n.parent

    def handle_data(self, data):
        if self.cur.tag not in ("script", "style"):
            self.cur.children.append(data)


def parse(page: str) -> Node:
    p = _Parser()
    p.feed(page)
    return p.root


def _close(value: float, shown: str) -> bool:
    dec = len(shown.split(".")[1]) if "." in shown else 0
    return math.isfinite(value) and abs(value - float(shown)) <= 0.5 * 10 ** -dec + 1e-9 * max(1, abs(value))


def _untagged_text(node: Node) -> str:
    return "".join(c if isinstance(c, str) else ("" if "data-col" in c.attrs else _untagged_text(c))
                   for c in node.children)


def check_numbers(page: str, out) -> dict:
    """Check every tagged number; returns {source: count checked}. Raises AssertionError on a
    mismatch or on a decimal number in a table cell that is not tagged."""
    from confbench.results import read_statistics

    out = Path(out)
    sm = pd.read_csv(out / "summary.csv", keep_default_na=False, na_values=[""])
    pf = pd.read_csv(out / "per_frame.csv", keep_default_na=False, na_values=[""])
    for df in (sm, pf):
        for c in ("dataset", "input", "method"):
            df[c] = df[c].astype(str)
    pf["frame"] = pf["frame"].astype(str)
    smi = sm.set_index(["dataset", "input", "method"])
    pfi = pf.set_index(["dataset", "input", "frame", "method"])
    stats = read_statistics(out)
    ok = pf[pf.status == "ok"]
    counts = {}
    root = parse(page)
    for n in root.walk():
        col = n.attrs.get("data-col")
        if col is None:
            continue
        shown = n.text().strip()
        ds, inp, m, fr = (n.key(k) for k in ("data-ds", "data-inp", "data-m", "data-frame"))
        src = n.attrs.get("data-src") or "summary"
        mul = float(n.key("data-mul") or 1)
        where = (src, ds, inp, m, fr, col, shown)
        if src == "ci":
            iv = stats.intervals[col][(ds, inp, m)]
            lo, hi = NUM.findall(shown)
            assert _close(iv["lo"], lo) and _close(iv["hi"], hi), (where, iv)
        elif src == "per_frame":
            assert _close(float(pfi.loc[(ds, inp, fr, m), col]) * mul, shown), where
        elif src == "pf-median":
            g = ok[(ok.method == m) & ((ok.dataset == ds) if ds is not None else True)]
            assert _close(float(g[col].median()) * mul, shown), where
        else:
            assert src == "summary", where
            assert _close(float(smi.loc[(ds, inp, m or "optimal"), col]) * mul, shown), where
        counts[src] = counts.get(src, 0) + 1
    for n in root.walk():
        if n.tag == "td" and "prov" not in (n.key("class") or ""):
            rest = _untagged_text(n)
            assert not re.search(r"\d\.\d", rest), ("untagged decimal number in a table cell", rest)
    return counts
