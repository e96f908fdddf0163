"""The package's layering: no import cycles, a short top level, a layout table that matches.

Exact structural checks on the source (ast), no imports run: every ``import`` and ``from ...
import`` anywhere in a module counts (inside functions and under ``TYPE_CHECKING`` too), and
so do ``importlib.import_module`` / ``find_spec`` calls with a constant name. A layer is a
first-level package (``rrr_drake.dynamics``); each top-level module is a layer of its own.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "rrr_drake"

#: At most this many modules at the top level of rrr_drake/ (``__init__`` and ``__main__``
#: not counted); the rest lives in the layer packages.
MAX_TOP_LEVEL_MODULES = 12


def _modules() -> dict[str, Path]:
    out = {}
    for f in sorted(PACKAGE.rglob("*.py")):
        parts = list(f.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = f
    return out


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The package's modules that ``name`` imports (``from p import m``: p.m if a module)."""

    def deepest(dotted: str) -> str | None:
        parts = dotted.split(".")
        while parts and ".".join(parts) not in modules:
            parts.pop()
        return ".".join(parts) or None

    here = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out |= {deepest(a.name) for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = here.split(".")[: len(here.split(".")) - node.level + 1]
                base = ".".join(up + ([node.module] if node.module else []))
            for a in node.names:
                sub = f"{base}.{a.name}"
                out.add(sub if sub in modules else deepest(base))
        elif isinstance(node, ast.Call) and node.args:
            f = node.func
            fname = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
            arg = node.args[0]
            if fname in ("import_module", "find_spec") and isinstance(arg, ast.Constant):
                out.add(deepest(str(arg.value)))
    return out - {None, name}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, on, stack, comps = {}, {}, set(), [], []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while not comp or comp[-1] != v:
                comp.append(stack.pop())
                on.discard(comp[-1])
            if len(comp) > 1:
                comps.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return comps


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {m: _imports(m, p, modules) for m, p in modules.items()}


def test_no_import_cycles():
    graph = _graph()
    assert graph["rrr_drake.cli"], "the scan found no imports"
    assert _cycles(graph) == []


def _layer(module: str) -> str:
    """The layer of a module: its first-level package (a top-level module is its own)."""
    return ".".join(module.split(".")[:2])


def test_no_import_cycles_between_layers():
    layers: dict[str, set[str]] = {}
    for m, targets in _graph().items():
        layers.setdefault(_layer(m), set()).update(_layer(t) for t in targets)
    for name, targets in layers.items():
        targets.discard(name)
        for t in targets:
            layers.setdefault(t, set())
    assert len(layers) > 10, sorted(layers)
    assert _cycles(layers) == []


def test_top_level_holds_few_modules():
    top = sorted(p.stem for p in PACKAGE.glob("*.py") if p.stem not in {"__init__", "__main__"})
    assert len(top) <= MAX_TOP_LEVEL_MODULES, top


def test_contributing_layout_names_every_package_and_top_level_module():
    text = (ROOT / "CONTRIBUTING.md").read_text(encoding="utf-8")
    layout = text.split("## Layout", 1)[1].split("\n## ", 1)[0]
    rows = dict(re.findall(r"^\| `([^`]+)` \| (.*) \|$", layout, re.MULTILINE))
    packages = {f"rrr_drake/{p.parent.name}/" for p in PACKAGE.glob("*/__init__.py")}
    assert packages <= set(rows), packages - set(rows)
    for where in rows:
        assert (ROOT / where).exists(), where
    top = {p.stem for p in PACKAGE.glob("*.py")} - {"__init__", "__main__"}
    named = set(re.findall(r"`(\w+)`", rows["rrr_drake/"]))
    assert top <= named, top - named
