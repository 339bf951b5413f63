"""The package's own imports form no circle: read from the source (every import, at module top
or inside a function), module by module."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "ego_pose_ros"


def module_name(path: Path, root: Path = PACKAGE) -> str:
    parts = (root.name, *path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph(sources: dict[str, str]) -> dict[str, set[str]]:
    """Module -> the package's modules it imports (``from a.b import c`` names the module
    a.b.c where that is a module, else a.b)."""
    graph = {m: set() for m in sources}
    for m, src in sources.items():
        for node in ast.walk(ast.parse(src, m)):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                for alias in node.names:
                    sub = f"{node.module}.{alias.name}"
                    target = sub if sub in sources else node.module
                    if target in sources and target != m:
                        graph[m].add(target)
            elif isinstance(node, ast.Import):
                graph[m].update(a.name for a in node.names if a.name in sources and a.name != m)
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []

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


def test_the_checker_finds_a_circle_through_an_import_inside_a_function():
    sources = {"p.a": "from p.b import f\n", "p.b": "def f():\n    from p import c\n",
               "p.c": "import p.a\n", "p.d": "from p.a import x\n"}
    assert circles(import_graph(sources)) == [["p.a", "p.b", "p.c"]]


def test_the_package_has_no_import_circle():
    sources = {module_name(p): p.read_text() for p in sorted(PACKAGE.rglob("*.py"))}
    graph = import_graph(sources)
    assert len(graph) > 50 and sum(map(len, graph.values())) > 200
    assert circles(graph) == []
