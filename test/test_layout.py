"""The package's layout holds: layers import one way, no import circle, small modules, rclpy in two places only.

Every module's imports are read with ``ast`` (including those inside functions),
so the checks see what Python would import, without importing anything.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "mapval_ros"
#: The rclpy layer: the node and the tools beside it.
ROS_LAYER = ("node", "tools")
#: The command line, over both.
CLI = ("cli",)
#: The ROS-free subpackages: nothing in them imports the layers above.
ROS_FREE = ("validation", "runtime", "dataset", "map", "localize", "bag", "synth", "study", "image_messages")
MAX_LINES = 350
#: Top-level names of the ROS client library and of ROS message packages.
ROS_IMPORTS = ("rclpy", "rcl_interfaces", "builtin_interfaces")


def _modules() -> dict[str, Path]:
    """Dotted module name → file, for every module of the package (a package by its ``__init__``)."""
    found = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        found[".".join(parts)] = path
    return found


MODULES = _modules()


def _imports(name: str, path: Path) -> set[str]:
    """Every absolute module name ``name`` imports; a ``from package import submodule`` counts as the submodule."""
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    imported: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            imported.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            submodules = [f"{module}.{alias.name}" for alias in node.names if f"{module}.{alias.name}" in MODULES]
            imported.update(submodules)
            if len(submodules) < len(node.names):
                imported.add(module)
    return imported


IMPORTS = {name: _imports(name, path) for name, path in MODULES.items()}


def _layer(module: str) -> str:
    """The subpackage a module lies in (``""`` at the top level; ``python -m mapval_ros`` is the CLI)."""
    if module == "mapval_ros.__main__":
        return "cli"
    parts = module.split(".")
    return parts[1] if len(parts) > 2 or (len(parts) == 2 and (PACKAGE / parts[1]).is_dir()) else ""


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each an import circle."""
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


def test_the_package_is_found_whole():
    assert {"mapval_ros", "mapval_ros.node.validator", "mapval_ros.validation.validator"} <= set(MODULES)
    assert all(_layer(m) in ROS_FREE + ROS_LAYER + CLI + ("",) for m in MODULES), sorted({_layer(m) for m in MODULES})


def test_no_import_circle_between_modules():
    graph = {name: {m for m in imported if m in MODULES and m != name} for name, imported in IMPORTS.items()}
    assert _cycles(graph) == []


def test_the_cycle_check_sees_a_circle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


@pytest.mark.parametrize("name", sorted(MODULES))
def test_module_is_small(name):
    lines = MODULES[name].read_text(encoding="utf-8").count("\n")
    assert lines <= MAX_LINES, f"{MODULES[name].relative_to(PACKAGE.parent)} has {lines} lines"


def test_only_node_and_tools_import_ros():
    def ros(module: str) -> bool:
        top = module.split(".")[0]
        return top in ROS_IMPORTS or top.endswith("_msgs")

    offenders = {
        name: sorted(filter(ros, imported))
        for name, imported in IMPORTS.items()
        if _layer(name) not in ROS_LAYER and any(map(ros, imported))
    }
    assert offenders == {}


def test_ros_free_layers_import_nothing_above_them():
    above = ROS_LAYER + CLI
    offenders = {
        name: sorted(m for m in imported if m.startswith("mapval_ros.") and _layer(m) in above)
        for name, imported in IMPORTS.items()
        if _layer(name) in ROS_FREE + ("",)
    }
    assert {name: found for name, found in offenders.items() if found} == {}
