"""The package's layout holds: floors import downwards only, no import circle, small modules, rclpy in two places.

Every module's imports are read with ``ast`` (including those inside functions),
so the checks see what Python would import, without importing anything.
:data:`FLOORS` is the one statement of the layer order (the README's layout table
follows it, and is checked against it).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "mapval_ros"
#: The floors of the package, bottom first: a module imports from its own subpackage and from lower floors
#: only; packages on one floor do not import each other. ``""`` is the top-level modules (errors, geo, ...).
FLOORS: tuple[tuple[str, ...], ...] = (
    ("",),
    ("map", "image_messages"),
    ("validation",),
    ("dataset",),
    ("localize",),
    ("runtime", "study", "synth"),
    ("bag",),
    ("node",),
    ("tools",),
    ("cli",),
)
FLOOR = {package: level for level, floor in enumerate(FLOORS) for package in floor}
#: The rclpy layer: the node and the tools beside it.
ROS_LAYER = ("node", "tools")
#: The command line, over both.
CLI = ("cli",)
#: The ROS-free subpackages: every floor below the rclpy layer.
ROS_FREE = tuple(p for floor in FLOORS[: FLOOR["node"]] for p in floor if p)
MAX_LINES = 350
#: The longest a function of the package may be, in lines from its ``def`` to its last line: past it, a
#: function does several jobs, each of which wants a name and a docstring of its own.
MAX_FUNCTION_LINES = 60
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


def _declares_arguments_only(function: ast.FunctionDef) -> bool:
    """Whether a function is nothing but calls, or names bound to calls: a command's argparse declarations,
    as long as its options are many, with no logic to split."""
    return all(
        isinstance(statement, (ast.Expr, ast.Assign)) and isinstance(statement.value, ast.Call)
        for statement in function.body
    )


def _long_functions(name: str, source: str) -> dict[str, int]:
    """``file:qualified name`` → lines of every function over :data:`MAX_FUNCTION_LINES` in ``source`` (module
    path ``name``, relative to the package); a ``register`` of cli/ that only declares arguments is exempt."""
    found: dict[str, int] = {}

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = (child.end_lineno or child.lineno) - child.lineno + 1
                exempt = name.startswith("cli/") and child.name == "register" and _declares_arguments_only(child)
                if lines > MAX_FUNCTION_LINES and not exempt:
                    found[f"{name}:{prefix}{child.name}"] = lines
                visit(child, f"{prefix}{child.name}.")
            elif isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.")

    visit(ast.parse(source), "")
    return found


def test_functions_are_short():
    found: dict[str, int] = {}
    for path in MODULES.values():
        found.update(_long_functions(path.relative_to(PACKAGE).as_posix(), path.read_text(encoding="utf-8")))
    assert found == {}


def test_the_function_check_sees_a_long_function_and_exempts_only_pure_declarations():
    body = "".join(f"    parser.add_argument('--o{i}')\n" for i in range(MAX_FUNCTION_LINES))
    declares = f"def register(subparsers):\n    parser = subparsers.add_parser('x')\n{body}"
    decides = declares + "    if parser:\n        return\n"
    assert _long_functions("cli/x_cmd.py", declares) == {}
    assert _long_functions("cli/x_cmd.py", decides) == {"cli/x_cmd.py:register": MAX_FUNCTION_LINES + 4}
    assert _long_functions("map/x.py", declares) == {"map/x.py:register": MAX_FUNCTION_LINES + 2}
    method = "class A:\n    def f(self):\n" + "".join(f"        x{i} = {i}\n" for i in range(MAX_FUNCTION_LINES))
    assert _long_functions("map/x.py", method) == {"map/x.py:A.f": MAX_FUNCTION_LINES + 1}
    assert _long_functions("map/x.py", "def f():\n" + "    x = 1\n" * (MAX_FUNCTION_LINES - 1)) == {}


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


def _upward(imports: dict[str, set[str]]) -> dict[str, list[str]]:
    """Per module, the package modules it imports from its own floor (another package) or a higher one."""
    found = {}
    for name, imported in imports.items():
        layer = _layer(name)
        wrong = sorted(
            m
            for m in imported
            if m.startswith("mapval_ros.") and _layer(m) != layer and FLOOR[_layer(m)] >= FLOOR[layer]
        )
        if wrong:
            found[name] = wrong
    return found


def test_every_package_is_on_a_floor():
    packages = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()}
    assert packages | {""} == set(FLOOR), "a package missing from FLOORS, or a floor without its package"


def test_every_module_imports_its_own_package_and_lower_floors_only():
    assert _upward(IMPORTS) == {}


def test_the_floor_check_sees_an_import_that_runs_up():
    assert _upward({"mapval_ros.map.tile": {"mapval_ros.dataset.caches", "mapval_ros.geo"}}) == {
        "mapval_ros.map.tile": ["mapval_ros.dataset.caches"]
    }
    assert _upward({"mapval_ros.study.frame": {"mapval_ros.runtime.settings"}}) != {}  # one floor, two packages


def _readme_layout_packages() -> list[str]:
    """The packages the README's layout table names, in its order (``mapval_ros/`` top level as ``""``)."""
    readme = (PACKAGE.parent / "README.md").read_text(encoding="utf-8")
    table = readme.split("## Layout", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"^\| `mapval_ros/([a-z_]*)/?`", table, flags=re.MULTILINE)


def test_the_readme_layout_table_lists_every_package_floor_by_floor():
    rows = _readme_layout_packages()
    assert sorted(rows) == sorted(FLOOR)
    assert [FLOOR[p] for p in rows] == sorted(FLOOR[p] for p in rows), "README rows out of FLOORS order"


def test_the_package_docstring_names_every_package():
    doc = ast.get_docstring(ast.parse((PACKAGE / "__init__.py").read_text(encoding="utf-8"))) or ""
    assert [p for p in FLOOR if p and f":mod:`~mapval_ros.{p}`" not in doc] == []
