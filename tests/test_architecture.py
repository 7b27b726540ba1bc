"""The package's shape: no import circle, nothing low imports anything high, the core knows no task.

Read from the source with :mod:`ast`, not by importing it: every ``import``
and ``from ... import`` of ilrl, at module level or inside a function (those
under ``if TYPE_CHECKING:`` are for annotations only and do not count).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "ilrl"

#: ilrl's own task plugins, which no generic module imports.
PLUGINS = ("ilrl.tasks.tabletop", "ilrl.tasks.panda")

#: From the bottom up; a module may import its own layer and the ones below.
LAYERS = (
    # The core: sequences, kernels, models, acquisition, the decision, records,
    # files and tables, the teaching protocols and the learner's loop with its parts.
    (
        "ilrl",
        "ilrl.actions",
        "ilrl.seeding",
        "ilrl.files",
        "ilrl.tables",
        "ilrl.motion",
        "ilrl.kernels",
        "ilrl.models",
        "ilrl.acquisition",
        "ilrl.decision",
        "ilrl.records",
        "ilrl.store",
        "ilrl.teaching",
        "ilrl.scene_labels",
        "ilrl.demonstrations",
        "ilrl.plotting",
        "ilrl.animation",
        "ilrl.tasks.contract",
        "ilrl.tasks.layout",
        "ilrl.tasks.base",
        "ilrl.tasks.spaces",
        "ilrl.tasks.registry",
        "ilrl.tasks.check",
        "ilrl.tasks",
        "ilrl.extensions",
        "ilrl.learner",
        "ilrl.baselines",
        # The teaching console: generic, and built by task plugins for their web teacher.
        "ilrl.web",
    ),
    # Task plugins sit beside the chain and meet it in the learner.
    PLUGINS,
    # Experiments and the command line on top.
    ("ilrl.experiments",),
    ("ilrl.cli",),
)

#: The generic layers, which never name a primitive, a reference point or a feature index.
GENERIC = (
    "ilrl.actions",
    "ilrl.kernels",
    "ilrl.models",
    "ilrl.acquisition",
    "ilrl.decision",
    "ilrl.records",
    "ilrl.store",
    "ilrl.extensions",
    "ilrl.learner",
    "ilrl.baselines",
    "ilrl.teaching",
    "ilrl.scene_labels",
    "ilrl.animation",
    "ilrl.web",
    "ilrl.tasks.contract",
    "ilrl.tasks.layout",
    "ilrl.tasks.base",
    "ilrl.tasks.registry",
    "ilrl.tasks.check",
)
TABLETOP_WORDS = ("grasp", "displace", "push", "retract", "store_a", "store_b", "start_0")


def module_name(path: Path) -> str:
    parts = path.relative_to(SRC).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip |= {id(n) for stmt in node.body for n in ast.walk(stmt)}
    return skip


def imports_of(name: str) -> set[str]:
    """The ilrl modules ``name`` imports at run time."""
    tree = ast.parse(MODULES[name].read_text())
    skip = _type_checking_nodes(tree)
    out: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            base = node.module
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base
                       for a in node.names]  # fmt: skip
        else:
            continue
        for target in targets:
            while target and target not in MODULES:
                target = target.rpartition(".")[0]
            if target.startswith("ilrl") and target != name:
                out.add(target)
    return out


GRAPH = {name: imports_of(name) for name in MODULES}


def layer_of(name: str) -> int:
    best, depth = None, -1
    for i, layer in enumerate(LAYERS):
        for prefix in layer:
            if (name == prefix or name.startswith(prefix + ".")) and len(prefix) > depth:
                best, depth = i, len(prefix)
    assert best is not None, f"{name} is in no layer of tests/test_architecture.py"
    return best


def test_every_module_is_in_a_layer():
    for name in MODULES:
        layer_of(name)


def test_no_import_circle():
    # A package's __init__ re-exports its modules; that edge is not a dependency of the
    # modules on each other, so packages are left out of the cycle search.
    packages = {name for name, path in MODULES.items() if path.name == "__init__.py"}
    graph = {n: {m for m in deps if m not in packages} for n, deps in GRAPH.items()}
    state: dict[str, int] = {}
    cycles: list[list[str]] = []

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        stack.append(node)
        for dep in sorted(graph.get(node, ())):
            if state.get(dep) == 1:
                cycles.append([*stack[stack.index(dep) :], dep])
            elif dep not in state:
                visit(dep, stack)
        stack.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [])
    assert not cycles, "import circles: " + "; ".join(" -> ".join(c) for c in cycles)


@pytest.mark.parametrize("name", sorted(MODULES))
def test_nothing_low_imports_anything_high(name):
    mine = layer_of(name)
    higher = sorted(dep for dep in GRAPH[name] if layer_of(dep) > mine)
    assert not higher, f"{name} (layer {mine}) imports higher layers: {higher}"


def _code_strings(tree: ast.AST) -> list[str]:
    """The string constants of the code, docstrings left out."""
    docstrings = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = getattr(node, "body", [])
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                docstrings.add(id(body[0].value))
    return [
        n.value
        for n in ast.walk(tree)
        if isinstance(n, ast.Constant) and isinstance(n.value, str) and id(n) not in docstrings
    ]


@pytest.mark.parametrize(
    "name", [n for n in sorted(MODULES) if any(n == g or n.startswith(g + ".") for g in GENERIC)]
)
def test_the_generic_layers_name_no_task(name):
    tree = ast.parse(MODULES[name].read_text())
    words = {w for s in _code_strings(tree) for w in re.findall(r"[a-z_0-9]+", s)}
    named = sorted(words & set(TABLETOP_WORDS))
    assert not named, f"{name} names the tabletop's vocabulary in its code: {named}"


def test_the_checks_see_real_edges():
    """A check that finds nothing because it reads nothing would pass too."""
    assert "ilrl.actions" in GRAPH["ilrl.learner"]
    assert "ilrl.tasks.tabletop.vocabulary" in GRAPH["ilrl.tasks.tabletop.env"]
    assert (
        layer_of("ilrl.experiments.run")
        > layer_of("ilrl.tasks.tabletop.env")
        > layer_of("ilrl.learner")
    )
    assert "push" in " ".join(
        _code_strings(ast.parse(MODULES["ilrl.tasks.tabletop.vocabulary"].read_text()))
    )


def test_the_parts_do_not_know_the_learner():
    """A part sees a :class:`~ilrl.extensions.PartView`, not the loop: no part module
    imports :mod:`ilrl.learner`, not even for its annotations."""
    parts = [n for n in MODULES if n == "ilrl.extensions" or n.startswith("ilrl.extensions.")]
    assert "ilrl.extensions.base" in parts and "ilrl.extensions.evidence" in parts
    for name in parts:
        tree = ast.parse(MODULES[name].read_text())
        named = {
            node.module
            for node in ast.walk(tree)
            if isinstance(node, ast.ImportFrom) and node.module
        } | {a.name for node in ast.walk(tree) if isinstance(node, ast.Import) for a in node.names}
        assert not {m for m in named if m == "ilrl.learner" or m.startswith("ilrl.learner.")}, name
    assert "ilrl.extensions" in GRAPH["ilrl.learner"]  # the loop knows its parts


def _is_plugin(name: str) -> bool:
    return any(name == p or name.startswith(p + ".") for p in PLUGINS)


@pytest.mark.parametrize("name", sorted(n for n in MODULES if not _is_plugin(n)))
def test_no_generic_module_imports_a_task_plugin(name):
    """The core, the experiments and the command line meet a task only through its Task
    (the entry points), not even for their annotations, so a plugin can be left out."""
    tree = ast.parse(MODULES[name].read_text())
    named = {
        node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom) and node.module
    } | {a.name for node in ast.walk(tree) if isinstance(node, ast.Import) for a in node.names}
    plugins = sorted(m for m in named if _is_plugin(m))
    assert not plugins, f"{name} imports the task plugins {plugins}; reach them through the Task"


def test_the_plugin_check_sees_the_plugins():
    assert _is_plugin("ilrl.tasks.tabletop.figures") and not _is_plugin("ilrl.tasks.base")
    assert any(_is_plugin(m) for m in GRAPH["ilrl.tasks.tabletop.plugin"])
    assert {"ilrl.cli", "ilrl.experiments.run", "ilrl.experiments.policy_map"} <= set(MODULES)
