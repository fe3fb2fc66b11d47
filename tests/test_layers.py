"""The package's shape: no import cycle between its modules, no module importing a higher layer.

Imports are read from the source (module level and inside functions, which are dependencies too).
The package's ``__init__`` is the facade over everything and is left out: importing
``swarm_env`` for ``__version__`` is not a dependency on every front end.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "swarm_env"

#: Layers from the bottom up: a module may import its own layer and the ones below, never above.
LAYERS = [
    ["config", "fields", "obstacles", "metrics", "neighbours", "control", "kernels", "_accel", "safe_set"],
    ["core", "base_model", "cbf", "tasks", "rendering", "_render_mixin"],
    ["infos", "pipeline", "step_paths"],
    ["policies", "rollout", "frontend"],
    ["parallel", "gym_env", "rl", "torchrl", "wrappers", "registration"],
    ["analysis", "evaluation", "train_callbacks", "train_config", "training", "benchmarl"],
    ["reproduce"],
    ["cli"],
]
RANK = {name: i for i, names in enumerate(LAYERS) for name in names}


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in ROOT.rglob("*.py")}


def _imports(path: Path, name: str, modules: dict[str, Path]) -> set[str]:
    """The package modules ``path`` imports (``from swarm_env import x`` counts as ``swarm_env.x`` if x is one)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        targets = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else []))
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]
        for t in targets:
            while t and t not in modules:
                t = t.rpartition(".")[0]
            if t and t != "swarm_env" and t != name:
                out.add(t)
    return out


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imports(path, name, modules) for name, path in modules.items() if name != "swarm_env"}


def _top(module: str) -> str:
    return module.split(".")[1]


def test_every_top_level_module_has_a_layer():
    missing = sorted({_top(m) for m in _graph()} - set(RANK))
    assert missing == [], f"give these modules a layer in LAYERS: {missing}"


def test_no_module_imports_a_higher_layer():
    graph = _graph()
    upward = sorted(
        f"{a} -> {b}" for a, deps in graph.items() for b in deps if RANK.get(_top(b), -1) > RANK.get(_top(a), len(LAYERS))
    )
    assert upward == []


def test_no_import_cycle():
    graph = _graph()
    state: dict[str, int] = {}
    cycles = []

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        for dep in sorted(graph.get(node, ())):
            if state.get(dep) == 1:
                cycles.append(" -> ".join([*stack[stack.index(dep) :], dep]))
            elif dep not in state:
                visit(dep, [*stack, dep])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert cycles == []


@pytest.mark.parametrize("fake", ["swarm_env.pipeline -> swarm_env.cli"])
def test_the_checks_can_fail(fake):
    """The layer check sees an upward import when there is one."""
    a, b = fake.split(" -> ")
    graph = {a: {b}}
    upward = [f"{x} -> {y}" for x, deps in graph.items() for y in deps if RANK[_top(y)] > RANK[_top(x)]]
    assert upward == [fake]
