"""The package's layout rules (issue #21): no import cycle between modules or between
subpackages, modules of at most 500 lines and functions of at most 80 outside the kernels.

Imports are read from the source (every ``import`` / ``from ... import`` anywhere in a module,
function-level ones included, since a lazy import is still a dependency). ``from pkg import
name`` counts as an import of ``pkg.name`` when that is a module, else of ``pkg``.
"""
import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "confbench"

#: numba kernels and generated-code modules: exempt from the size rules (unrolled loops)
KERNELS = {"confbench.methods.ddcv.kernels_numba", "confbench.methods.handcrafted_kernels",
           "confbench.methods.cost_measures_kernels", "confbench.methods.cost_fused_kernels",
           "confbench.inputs.adcensus_kernels"}
#: modules still over a limit (issue #21 open): each must still be over, so the list only shrinks
OVER_LIMIT: set = set()


def _modules():
    mods = {}
    for p in ROOT.rglob("*.py"):
        parts = p.relative_to(ROOT.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        mods[name] = p
    return mods


def _graph(mods):
    g = defaultdict(set)
    for name, p in mods.items():
        pkg = name if p.name == "__init__.py" else name.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(p.read_text())):
            targets = []
            if isinstance(node, ast.ImportFrom):
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1] if node.level else []
                target = ".".join(base + ([node.module] if node.module else [])) if node.level else (node.module or "")
                subs = [f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in mods]
                targets = subs + ([target] if len(subs) < len(node.names) else [])
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            g[name].update(t for t in targets if t in mods and t != name)
    return g


def _cycles(graph, nodes):
    """Strongly connected components with more than one node (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(nodes):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle_between_modules():
    mods = _modules()
    assert _cycles(_graph(mods), mods) == []


def test_no_import_cycle_between_subpackages():
    mods = _modules()
    top = lambda m: ".".join(m.split(".")[:2])  # noqa: E731
    pk = defaultdict(set)
    for a, bs in _graph(mods).items():
        if mods[a].name == "__init__.py":
            continue  # a package's own re-exports
        pk[top(a)].update(top(b) for b in bs if top(b) != top(a))
    assert _cycles(pk, set(pk)) == []


def _over(mods):
    over = {}
    for name, p in mods.items():
        if name in KERNELS:
            continue
        src = p.read_text()
        long = [f"{n.name} ({n.end_lineno - n.lineno + 1} lines)" for n in ast.walk(ast.parse(src))
                if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and n.end_lineno - n.lineno + 1 > 80]
        n_lines = len(src.splitlines())
        if n_lines > 500 or long:
            over[name] = (n_lines, long)
    return over


def test_modules_and_functions_within_limits():
    over = _over(_modules())
    assert set(over) <= OVER_LIMIT, {k: v for k, v in over.items() if k not in OVER_LIMIT}
    stale = OVER_LIMIT - set(over)
    assert not stale, f"now within the limits: remove {sorted(stale)} from OVER_LIMIT"
    assert all(k in _modules() for k in KERNELS), "a kernel module was renamed: update KERNELS"


def test_the_checker_sees_a_cycle(tmp_path):
    """The cycle finder itself: a two-module loop and a three-package loop are found."""
    assert _cycles({"a": {"b"}, "b": {"a"}, "c": {"a"}}, {"a", "b", "c"}) == [["a", "b"]]
    assert _cycles({"x": {"y"}, "y": {"z"}, "z": {"x"}}, {"x", "y", "z"}) == [["x", "y", "z"]]
    assert _cycles({"x": {"y"}, "y": set()}, {"x", "y"}) == []


#: methods that still import an input source (issue #35 open): each must still do, so the list only shrinks
METHODS_IMPORTING_INPUTS = {"confbench.methods.cost_measures"}


def test_methods_import_no_input_source():
    """What methods read from files goes through confbench.io.layout (one naming rule), not through
    the input sources of confbench.inputs."""
    mods = _modules()
    assert mods, "no module found: the layout rules would check nothing"
    g = _graph(mods)
    importing = {a for a, bs in g.items() if a.startswith("confbench.methods")
                 and any(b == "confbench.inputs" or b.startswith("confbench.inputs.") for b in bs)}
    assert importing == METHODS_IMPORTING_INPUTS, importing
