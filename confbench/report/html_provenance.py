"""The report's provenance block (run.json for people): collapsed, last on the page, key/value
lists (protocol, prior, datasets, inputs, methods, timing, machine, versions, overrides, failures,
warnings), nested values written as ``key = value`` text, never as JSON dumps."""
from __future__ import annotations

from typing import Iterable, List, Tuple

from .html_base import details, e
from .tables import display_name, reldepth_label

MAX_VALUE = 400


def human(v, depth: int = 0) -> str:
    """A run.json value as short text: dicts as ``k = v; ...``, lists comma-separated."""
    if isinstance(v, dict):
        s = "; ".join(f"{k} = {human(x, depth + 1)}" for k, x in v.items() if x not in (None, "", [], {}))
        s = s or "-"
        return f"({s})" if depth else s
    if isinstance(v, (list, tuple)):
        return ", ".join(human(x, depth + 1) for x in v) or "-"
    if v is None or v == "":
        return "-"
    return str(v)


def _short(s: str) -> str:
    return s if len(s) <= MAX_VALUE else s[:MAX_VALUE - 1] + "…"


def kv(items: Iterable[Tuple[str, object]]) -> str:
    rows = "".join(f"<dt>{e(k)}</dt><dd>{e(_short(human(v)))}</dd>" for k, v in items)
    return f"<dl>{rows}</dl>" if rows else '<p class="note">none</p>'


def _run(meta: dict, name: str) -> List[Tuple[str, object]]:
    return [("results folder", name), ("status", meta.get("status")), ("started", meta.get("started")),
            ("finished", meta.get("finished")), ("confbench", meta.get("confbench_version")),
            ("git revision", meta.get("git") or "unknown"), ("results format", meta.get("format")),
            ("configuration fingerprint", meta.get("fingerprint")),
            ("executor", (meta.get("executor") or {}).get("type"))]


def _prior(meta: dict) -> List[Tuple[str, object]]:
    items = [("prior", reldepth_label(meta))]
    if meta.get("reldepth_simulated"):
        items.append(("SIMULATED", "the prior was simulated from ground truth: prior-guided figures do not "
                                   "measure a monocular network"))
    return items


def _datasets(meta: dict) -> List[Tuple[str, object]]:
    frames = meta.get("frames") or {}
    out = []
    for d in (meta.get("config") or {}).get("datasets", []):
        label = d.get("label") or d.get("name")
        out.append((label, {"adapter": d.get("name"), "split": d.get("split"), "inputs": d.get("inputs"),
                            "frames": len(frames.get(label, [])) or None, "root": d.get("root")}))
    return out


def _methods(meta: dict) -> str:
    rows = []
    kernels = meta.get("kernels") or {}
    for label, m in (meta.get("methods") or {}).items():
        k = kernels.get(label) or {}
        rows.append("<tr>" + "".join(f"<td>{e(_short(human(x)))}</td>" for x in (
            display_name(meta, label), m.get("name", label), m.get("family"), m.get("description"),
            m.get("params"), k.get("backend"), m.get("provenance"))) + "</tr>")
    head = "".join(f"<th>{h}</th>" for h in ("method", "code", "family", "what it is", "parameters",
                                              "kernel", "provenance"))
    return f'<table class="prov"><thead><tr>{head}</tr></thead><tbody>{"".join(rows)}</tbody></table>'


def _machine(meta: dict) -> List[Tuple[str, object]]:
    m = {**(meta.get("machine") or {})}
    m["gpu"] = m.get("gpu") or "none"
    return [(k, m.get(k)) for k in ("cpu", "gpu", "host", "platform", "threads", "onnxruntime_providers") if k in m]


def provenance(meta: dict, name: str) -> str:
    """The whole block, collapsed."""
    proto = meta.get("protocol") or {}
    parts = [details("Run", kv(_run(meta, name)), open_=True),
             details("Protocol", f'<p>{e(meta.get("protocol_text", ""))}</p>' + kv(proto.items())),
             details("Relative-depth prior", kv(_prior(meta)), open_=bool(meta.get("reldepth_simulated"))),
             details("Datasets", kv(_datasets(meta))),
             details("Inputs", kv((n, s) for n, s in (meta.get("input_sources") or {}).items())),
             details("Methods", _methods(meta)),
             details("Timing", kv((meta.get("timing") or {}).items())),
             details("Machine", kv(_machine(meta))),
             details("Versions", kv(((meta.get("machine") or {}).get("versions") or {}).items()))]
    for title, key in (("Overrides", "overrides"), ("Failures", "failures"), ("Warnings", "warnings")):
        vals = meta.get(key) or []
        parts.append(details(f"{title} ({len(vals)})", kv((str(i + 1), v) for i, v in enumerate(vals))))
    return details("Provenance (run.json)", "".join(parts), cls="prov-all")
