"""The import arrows of docs/developer-guide.md, checked on the source (AST): every import, at module level or
deferred inside a function, points down the layers, and no module reaches itself through its imports."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "workbench"

# Lower rank = lower layer; a module may import its own rank or lower. Longest prefix wins.
LAYERS = {
    "workbench": 0,                       # the package's __init__ (the version)
    "workbench.core.errors": 0,
    "workbench.core.paths": 0,
    "workbench.core.geometry": 1,
    "workbench.core.model": 2,
    "workbench.core.io": 3,
    "workbench.core.reference": 4,
    "workbench.core.anthropometry": 5,
    "workbench.core.fitting": 5,
    "workbench.core.simulation": 5,
    "workbench.core.aging": 6,
    "workbench.core.surgery": 6,
    "workbench.document": 7,
    "workbench.render": 7,
    "workbench.report": 8,
    "workbench.gui": 9,
    "workbench.commands": 10,
    "workbench.cli": 11,
}
# Sibling packages of one rank do not import each other (fitting, simulation and anthropometry stand apart;
# document and render too): only the listed pairs may.
SIBLINGS_ALLOWED = {("workbench.core.fitting", "workbench.core.anthropometry")}
FORBIDDEN_IN_CORE = ("PySide6", "pyvistaqt", "pyvista", "vtkmodules.vtkRendering", "workbench.document",
                     "workbench.gui", "workbench.render", "workbench.report")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def is_module(name: str) -> bool:
    rel = Path(*name.split("."))
    return (ROOT / rel).with_suffix(".py").is_file() or (ROOT / rel / "__init__.py").is_file()


def imports_of(path: Path) -> set[str]:
    """Every workbench module ``path`` imports (``from pkg import mod`` counts as importing ``pkg.mod``)."""
    me = module_name(path)
    package = me if path.name == "__init__.py" else me.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module != "__future__":
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([node.module] if node.module else []))
            for a in node.names:
                found.add(f"{base}.{a.name}" if is_module(f"{base}.{a.name}") else base)
    return {m for m in found if m == "workbench" or m.startswith("workbench.")} | \
        {m for m in found if m.split(".")[0] in ("PySide6", "pyvistaqt", "pyvista", "vtkmodules")}


def layer_of(name: str) -> tuple[str, int]:
    best = max((p for p in LAYERS if name == p or name.startswith(p + ".")), key=len)
    return best, LAYERS[best]


GRAPH = {module_name(p): imports_of(p) for p in PACKAGE.rglob("*.py")}


def test_the_graph_is_read():
    assert len(GRAPH) > 100
    assert "workbench.core.geometry.mesh" in GRAPH["workbench.core.fitting.surface"]
    assert any(m.startswith("PySide6") for m in GRAPH["workbench.gui.main_window"])


def _cycles(graph: dict) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root] & graph.keys())))]
        index[root] = low[root] = counter[0]; counter[0] += 1
        stack.append(root); on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        x = stack.pop(); on.discard(x); comp.append(x)
                        if x == v:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
            elif w not in index:
                index[w] = low[w] = counter[0]; counter[0] += 1
                stack.append(w); on.add(w)
                work.append((w, iter(sorted(graph[w] & graph.keys()))))
            elif w in on:
                low[v] = min(low[v], index[w])
    return out


def test_no_import_cycles():
    cycles = _cycles(GRAPH)
    assert not cycles, "import cycles: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


@pytest.mark.parametrize("module", sorted(GRAPH))
def test_every_import_points_down_the_layers(module):
    mine, rank = layer_of(module)
    upward = []
    for target in GRAPH[module]:
        if not target.startswith("workbench"):
            continue
        theirs, their_rank = layer_of(target)
        sideways = (their_rank == rank and rank > 0 and theirs != mine and (mine, theirs) not in SIBLINGS_ALLOWED
                    and not (mine.startswith(theirs) or theirs.startswith(mine)))
        if their_rank > rank or sideways:
            upward.append(target)
    assert not upward, f"{module} ({mine}, layer {rank}) imports upwards or sideways: {sorted(upward)}"


@pytest.mark.parametrize("module", sorted(m for m in GRAPH if m.startswith("workbench.core")))
def test_core_knows_no_qt_rendering_document_gui_or_report(module):
    bad = sorted(t for t in GRAPH[module] if t.startswith(FORBIDDEN_IN_CORE))
    assert not bad, f"{module} imports {bad}"
