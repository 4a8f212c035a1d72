"""The layout shows the architecture: sub-packages by layer with no import cycles, learning
and the simulated robot free of nodes, and the public API where users import it."""

from __future__ import annotations

import ast
from importlib.metadata import entry_points
from pathlib import Path

import walker_ros
from walker_ros.executables import EXECUTABLES

PACKAGE = Path(walker_ros.__file__).parent
# What a layer may not import (walker_ros modules by prefix, or other packages).
FORBIDDEN = {
    "walker_ros.robot": ("walker_ros.learning", "walker_ros.deployment", "walker_ros.nodes"),
    "walker_ros.learning": ("walker_ros.nodes", "walker_ros.testing", "walker_ros.cli", "rclpy"),
    "walker_ros.deployment": (
        "walker_ros.nodes",
        "walker_ros.testing",
        "walker_ros.cli",
        "walker_ros.learning",  # learning builds its deployed acts from deployment, not back
    ),
    "walker_ros.bags": ("walker_ros.nodes", "walker_ros.learning", "walker_ros.testing"),
}


def module_name(path: Path) -> str:
    name = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return name.removesuffix(".__init__")


def imports(path: Path) -> set[str]:
    """Every module `path` imports, at the top or inside a function."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module)
            found |= {f"{node.module}.{alias.name}" for alias in node.names}
        elif isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
    return found


def import_graph() -> dict[str, set[str]]:
    graph = {module_name(p): imports(p) for p in PACKAGE.rglob("*.py")}
    return {
        module: {d for d in deps if d in graph and d != module and not module.startswith(d + ".")}
        for module, deps in graph.items()
    }


def test_no_module_imports_itself_through_others():
    graph = import_graph()
    state: dict[str, str] = {}

    def visit(module: str, path: list[str]) -> None:
        state[module] = "open"
        for dep in sorted(graph[module]):
            assert state.get(dep) != "open", " -> ".join([*path, module, dep])
            if dep not in state:
                visit(dep, [*path, module])
        state[module] = "done"

    for module in sorted(graph):
        if module not in state:
            visit(module, [])


def test_each_layer_leaves_the_ones_above_it_alone():
    for path in PACKAGE.rglob("*.py"):
        module = module_name(path)
        for layer, forbidden in FORBIDDEN.items():
            if module == layer or module.startswith(layer + "."):
                bad = {
                    i
                    for i in imports(path)
                    if i.split(".")[0] in forbidden or i.startswith(forbidden)
                }
                assert not bad, f"{module} imports {sorted(bad)}"


def top_level_imports(path: Path) -> set[str]:
    """The modules `path` imports when it is imported (not inside a function or class)."""
    found = set()
    for node in ast.parse(path.read_text()).body:
        for child in ast.walk(node) if not isinstance(node, ast.FunctionDef | ast.ClassDef) else ():
            if isinstance(child, ast.ImportFrom) and child.module:
                found.add(child.module)
            elif isinstance(child, ast.Import):
                found |= {alias.name for alias in child.names}
    return found


def test_the_policy_nodes_reach_neither_learning_nor_torch():
    """What a policy node imports, at its top or inside a function, stays out of learning/,
    and none of it imports torch on import: only a `.pt` given as the model loads torch
    (deployment.torch_files, inside the function that reads one)."""
    graph, paths = import_graph(), {module_name(p): p for p in PACKAGE.rglob("*.py")}
    reached, todo = set(), ["walker_ros.nodes.policy"]
    while todo:
        module = todo.pop()
        if module not in reached:
            reached.add(module)
            todo += [dep for dep in graph[module] if dep in paths]
            todo += [p for p in paths if p != module and module.startswith(p + ".")]
    assert not {m for m in reached if m.startswith("walker_ros.learning")}, sorted(reached)
    assert "walker_ros.deployment.torch_files" in reached  # a .pt still loads
    for module in sorted(reached):
        torch = {i for i in top_level_imports(paths[module]) if i.split(".")[0] == "torch"}
        assert not torch, f"{module} imports {sorted(torch)} on import"
    lazy = {m for m in reached if any(i.split(".")[0] == "torch" for i in imports(paths[m]))}
    assert lazy == {"walker_ros.deployment.torch_files"}


def test_a_learner_leaves_the_other_learners_alone():
    """A learner is its folder under learning/ plus common/; common/ imports no learner."""
    learning = PACKAGE / "learning"
    learners = {p.name for p in learning.iterdir() if (p / "__init__.py").is_file()} - {"common"}
    for path in learning.rglob("*.py"):
        own = path.relative_to(learning).parts[0]
        others = learners - {own}
        bad = {
            i
            for i in imports(path)
            if i.startswith("walker_ros.learning.") and i.split(".")[2] in others
        }
        assert not bad, f"{module_name(path)} imports {sorted(bad)}"


def test_the_public_api_is_where_users_import_it():
    from walker_ros.ros_env import RosWalkerEnv
    from walker_ros.testing import ros, walker_sim

    assert callable(walker_ros.policy_node) and callable(walker_ros.run_policy)
    assert walker_ros.PolicyNode.__name__ == "PolicyNode"
    assert RosWalkerEnv.__module__ == "walker_ros.ros_env"
    assert callable(ros) and callable(walker_sim)
    (plugin,) = [ep for ep in entry_points(group="pytest11") if ep.name == "walker_ros"]
    assert plugin.value == "walker_ros.testing"
    scripts = {ep.name: ep.value for ep in entry_points(group="console_scripts")}
    assert scripts["walker-ros"] == "walker_ros.cli:main"
    assert {name: scripts[name] for name in EXECUTABLES} == {
        name: f"walker_ros.nodes.entry:{name}" for name in EXECUTABLES
    }
