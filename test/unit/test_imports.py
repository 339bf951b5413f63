"""The package's structure, read from its source: no import circle, no arrow from a lower
layer to a higher one, nodes that load no training code, imports at module top, and modules
and functions short enough to read."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "ego_pose_ros"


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


# The package's layers, lowest first (README, "What is here"): a module may import its own
# layer's modules and those of the layers below, never one above.
LAYERS = (
    ("atomic", "configfile", "geometry", "bvh", "checkpoint", "cluster", "recording"),
    ("humanoid",),
    ("motion",),
    ("scene",),
    ("dataset",),
    ("kinematic",),
    ("dynamics",),
    ("ros",),
    ("nodes", "graph", "launcher"),
    ("evaluation",),
    ("verbs", "verbs_physics", "cli"),
)
LAYER_OF = {part: i for i, names in enumerate(LAYERS) for part in names}

# What the running estimator loads: the nodes' imports reach no training code, no dataset
# synthesis, no benchmark and no gymnasium.
NODES = ("bag_player", "camera_vio", "kinematic", "object_pose", "physics_policy", "recorder")
TRAINING = ("ego_pose_ros.dynamics.env", "ego_pose_ros.dynamics.ppo",
            "ego_pose_ros.dynamics.rollout", "ego_pose_ros.dynamics.train",
            "ego_pose_ros.dynamics.run_state", "ego_pose_ros.dynamics.finetune",
            "ego_pose_ros.dynamics.targets", "ego_pose_ros.kinematic.train",
            "ego_pose_ros.dataset", "ego_pose_ros.evaluation")

# The modules whose functions import the package's own modules: each verb loads only what
# it runs, so that `ego_pose --help` and a verb's argument errors answer in a fraction of a
# second instead of after torch, MuJoCo and OpenCV have loaded.
LAZY_IMPORTS = ("ego_pose_ros.verbs", "ego_pose_ros.verbs_physics")


def _sources() -> dict[str, str]:
    return {module_name(p): p.read_text() for p in sorted(PACKAGE.rglob("*.py"))}


def _part(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def upward_arrows(graph: dict[str, set[str]]) -> list[str]:
    out = []
    for a, targets in graph.items():
        for b in targets:
            if _part(a) and _part(b) and LAYER_OF[_part(b)] > LAYER_OF[_part(a)]:
                out.append(f"{a} -> {b}")
    return sorted(out)


def closure(graph: dict[str, set[str]], start: str) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo.extend(graph[m])
    return seen


def external_imports(src: str) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, ast.Import):
            out.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module.split(".")[0])
    return out


def test_every_part_of_the_package_has_a_layer():
    parts = {_part(m) for m in _sources()} - {""}
    assert parts == set(LAYER_OF), parts ^ set(LAYER_OF)


def test_the_checker_finds_an_arrow_that_points_up():
    graph = {"ego_pose_ros.humanoid.model": {"ego_pose_ros.motion.retarget"},
             "ego_pose_ros.motion.retarget": {"ego_pose_ros.humanoid.layout"},
             "ego_pose_ros.humanoid.layout": set()}
    assert upward_arrows(graph) == ["ego_pose_ros.humanoid.model -> ego_pose_ros.motion.retarget"]


def test_no_import_points_to_a_higher_layer():
    assert upward_arrows(import_graph(_sources())) == []


def test_the_nodes_load_no_training_code_and_no_gymnasium():
    sources = _sources()
    graph = import_graph(sources)
    for node in NODES:
        reached = closure(graph, f"ego_pose_ros.nodes.{node}")
        assert not [m for m in reached if m.startswith(TRAINING)], node
        loaded = set().union(*(external_imports(sources[m]) for m in reached))
        assert "gymnasium" not in loaded, node


def test_the_package_imports_its_own_modules_at_module_top():
    inside = []
    for m, src in _sources().items():
        if m in LAZY_IMPORTS:
            continue
        for fn in ast.walk(ast.parse(src)):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for node in ast.walk(fn):
                    if isinstance(node, ast.ImportFrom) and (node.module or "").startswith(
                            "ego_pose_ros"):
                        inside.append(f"{m}:{node.lineno}")
                    elif isinstance(node, ast.Import) and any(
                            a.name.startswith("ego_pose_ros") for a in node.names):
                        inside.append(f"{m}:{node.lineno}")
    assert inside == []


MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 80
ARGUMENT_PARSER = "ego_pose_ros.cli:build_parser"  # one add_argument after another


def test_no_module_over_400_lines_and_no_function_over_80():
    long = []
    for m, src in _sources().items():
        if src.count("\n") > MAX_MODULE_LINES:
            long.append(f"{m}: {src.count(chr(10))} lines")
        for fn in ast.walk(ast.parse(src)):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)) \
                    and f"{m}:{fn.name}" != ARGUMENT_PARSER:
                length = fn.end_lineno - fn.lineno + 1
                if length > MAX_FUNCTION_LINES:
                    long.append(f"{m}:{fn.name}: {length} lines")
    assert long == []
