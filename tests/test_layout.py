"""The package's layout is its data flow: no import cycles, and no stage that imports a
later one (the simulator renders with the shared camera and rack model, never with the
solvers, the pipeline or the drawing code).

Imports are read from the source (``ast``), so an import inside a function counts as
much as one at the top: a cycle through a deferred import is still a cycle."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"


def module_name(path: Path) -> str:
    parts = path.relative_to(SRC).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """{module: the vibrack modules it imports}; ``from pkg import name`` counts as an
    import of ``pkg.name`` where that is a module, else of ``pkg``."""
    files = {module_name(p): p for p in SRC.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        is_package = path.name == "__init__.py"
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                deps |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = name.split(".") if is_package else name.split(".")[:-1]
                    base = base[: len(base) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                subs = {f"{target}.{a.name}" for a in node.names} & files.keys()
                deps |= subs or {target}
        graph[name] = {d for d in deps if d in files and d != name}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan 1972)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def reachable(graph: dict[str, set[str]], start: str) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        for w in graph[todo.pop()] - seen:
            seen.add(w)
            todo.append(w)
    return seen


GRAPH = import_graph()


def test_the_graph_is_read():
    assert "vibrack.pipeline.angle_pipeline" in GRAPH
    assert "vibrack.geometry.solvers" in GRAPH["vibrack.pipeline.angle_pipeline"] | reachable(
        GRAPH, "vibrack.pipeline.angle_pipeline"
    )


def test_no_import_cycles():
    assert cycles(GRAPH) == []


def test_the_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


@pytest.mark.parametrize("module", sorted(m for m in GRAPH if m.startswith("vibrack.sim")))
def test_the_simulator_uses_only_the_shared_model(module):
    """Stage 1 (the simulator) may use the shared model (rack, camera, angles, errors)
    and the data-set writers, never the solvers, the pipeline or the drawing code."""
    later = ("vibrack.geometry", "vibrack.pipeline", "vibrack.viz", "vibrack.apps")
    bad = sorted(m for m in reachable(GRAPH, module) if m.startswith(later))
    assert bad == [], f"{module} reaches {bad}"


@pytest.mark.parametrize("module", ["vibrack.rack", "vibrack.camera", "vibrack.angles"])
def test_the_shared_model_is_a_leaf(module):
    assert reachable(GRAPH, module) <= {"vibrack", "vibrack.errors"}, reachable(GRAPH, module)


def test_the_public_names_stay_importable():
    from vibrack.geometry import solvers
    from vibrack.pipeline import AnglePipeline

    assert callable(AnglePipeline) and hasattr(solvers, "AngleEstimator")
