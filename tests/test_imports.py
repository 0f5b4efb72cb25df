"""The import graph of the project's Python packages has no circles.

Every ``import`` statement counts, the ones inside functions too (a deferred import only hides
a circle from the interpreter, not from a reader): module A imports B when any statement in A
names B or a name inside B. The layers are checked too: no library module imports launch,
study or node code (the packages are ordered in :data:`LAYERS`).
"""

from __future__ import annotations

import ast
from pathlib import Path

from conftest import ROOT

SOURCES = [ROOT / "offline" / "src", *sorted((ROOT / "ros2_ws" / "src").glob("aps_*"))]
#: Package layers, lowest first: a package may import only packages of its own layer or below.
LAYERS = [
    {"aps_offline"},
    {"aps_common"},
    {"aps_plant", "aps_cgm", "aps_pump", "aps_controller", "aps_design"},
    {"aps_bag", "aps_viz"},
    {"aps_bringup"},
    {"aps_study"},
]


def modules() -> dict[str, Path]:
    """Every module of the project: dotted name -> file."""
    out = {}
    for src in SOURCES:
        for f in src.rglob("*.py"):
            rel = f.relative_to(src).with_suffix("")
            parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
            if parts and parts[0].startswith("aps_") and "tests" not in parts:
                out[".".join(parts)] = f
    return out


def imports(name: str, path: Path, known: dict[str, Path]) -> set[str]:
    """The project modules ``name`` imports (anywhere in the file)."""
    is_pkg = path.name == "__init__.py"
    out: set[str] = set()

    def add(target: str) -> None:
        while target and target not in known:
            target = target.rpartition(".")[0]
        if target and target != name:
            out.add(target)

    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for a in node.names:
                add(a.name)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_pkg else name.split(".")[:-1]
                base = base[:len(base) - (node.level - 1)]
                mod = ".".join([*base, *([node.module] if node.module else [])])
            else:
                mod = node.module or ""
            for a in node.names:  # `from pkg import module` imports the module
                full = f"{mod}.{a.name}"
                add(full if full in known else mod)
    return out


def import_graph() -> dict[str, set[str]]:
    """module -> the project modules it imports."""
    known = modules()
    return {n: imports(n, p, known) for n, p in known.items()}


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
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

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def layer(module: str) -> int:
    pkg = module.split(".")[0]
    return next(i for i, s in enumerate(LAYERS) if pkg in s)


def test_finder_sees_a_circle() -> None:
    """The checker itself: a two-module loop and a three-module loop are found."""
    g = {"a": {"b"}, "b": {"a"}, "c": {"d"}, "d": {"e"}, "e": {"c"}, "f": {"a"}}
    assert sorted(circles(g)) == [["a", "b"], ["c", "d", "e"]]


def test_graph_is_read() -> None:
    """The graph has the edges one knows are there (relative and deferred imports)."""
    g = import_graph()
    assert "aps_common.topics" in g["aps_bringup.monitor"]
    assert "aps_bringup.monitor" in g["aps_bringup.harness"]
    assert len(g) > 80


def test_no_import_circles() -> None:
    found = circles(import_graph())
    assert not found, f"{len(found)} import circle(s): {found}"


def test_layers() -> None:
    """No arrow from a lower package layer up to a higher one."""
    g = import_graph()
    up = sorted(f"{a} -> {b}" for a, bs in g.items() for b in bs if layer(b) > layer(a))
    assert not up, "imports up the layers: " + "; ".join(up)
