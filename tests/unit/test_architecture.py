"""The floors of DESIGN.md, enforced on the source: arrows only run down, no cycles, pure code
does no I/O, and imports sit at the top of their modules.

Floor 1 is ``swarm`` without ``swarm.app``; floor 2 is ``agent``, ``world``, ``hw_adapter`` and
``dashboards``, each importing floor 1 and itself only; the roof ``swarm.app`` may import
anything. The checks walk the AST of every module (imports inside functions included), so a
hidden import cannot slip past them. docs/architecture.md is the page these rules belong to.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("swarm", "agent", "world", "hw_adapter", "dashboards")
NODES = ("agent", "world", "hw_adapter", "dashboards")
ROOF = "swarm.app"

# Pure code: the control law, the simulation step and the shared geometry (DESIGN.md, "pure
# code (no I/O, no clock, no Zenoh)"). A stopwatch (time.perf_counter) is allowed: the summary's
# control_step_us and qp_solve_us are measured inside the step, and it reads no world clock.
PURE = (
    "agent.control",
    "world.sim",
    "world.lidar",
    "world.obstacles",
    "swarm.geometry",
    "swarm.config",
    "swarm.plausible",
    "swarm.staleness",
)
IO_MODULES = frozenset(
    {
        "zenoh",
        "rerun",
        "rclpy",
        "socket",
        "subprocess",
        "threading",
        "multiprocessing",
        "asyncio",
        "os",
        "io",
        "pathlib",
        "shutil",
        "logging",
        "signal",
    }
)
IO_CALLS = frozenset({"print", "open", "input"})
STOPWATCH = frozenset({"perf_counter", "perf_counter_ns"})

# Imports that may sit inside a function: optional heavy dependencies, each imported only where
# it is used so that a core install (no dashboards or ros extra) still runs every other command.
# ROS 2's message packages come with rclpy; the dashboards' modules that import rerun at their
# top are imported lazily for the same reason as rerun itself.
LAZY_OK = frozenset(
    {
        "rerun",
        "rclpy",
        "rosbags",
        "builtin_interfaces",
        "geometry_msgs",
        "nav_msgs",
        "rosgraph_msgs",
        "sensor_msgs",
        "std_msgs",
        "PIL",
        "selenium",
        "cryptography",
        "dashboards.rerun_view",
    }
)


@dataclass(frozen=True)
class Import:
    module: str  # the importing module, dotted
    target: str  # the imported module, dotted (absolute)
    line: int
    in_function: bool


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _sources() -> Iterator[tuple[str, Path, ast.Module]]:
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            yield _module_name(path), path, ast.parse(path.read_text(encoding="utf-8"))


def _imports_of(module: str, tree: ast.Module, *, is_package: bool) -> Iterator[Import]:
    def walk(node: ast.AST, in_function: bool) -> Iterator[Import]:
        for child in ast.iter_child_nodes(node):
            inside = in_function or isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef)
            if isinstance(child, ast.Import):
                for alias in child.names:
                    yield Import(module, alias.name, child.lineno, in_function)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = module.split(".")
                    base = base[: len(base) - child.level + (1 if is_package else 0)]
                    target = ".".join([*base, child.module] if child.module else base)
                else:
                    target = child.module or ""
                yield Import(module, target, child.lineno, in_function)
                # `from pkg import mod` imports the module pkg.mod when there is one.
                for alias in child.names:
                    sub = f"{target}.{alias.name}"
                    if _is_project_module(sub):
                        yield Import(module, sub, child.lineno, in_function)
            yield from walk(child, inside)

    yield from walk(tree, False)


def _is_project_module(name: str) -> bool:
    path = ROOT / Path(*name.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def _floor(module: str) -> str:
    """'roof', a node package's name, or 'floor1'; '' for outside the project."""
    top = module.split(".")[0]
    if module == ROOF or module.startswith(ROOF + ".") or module == "swarm.__main__":
        return "roof"
    if top in NODES:
        return top
    if top == "swarm":
        return "floor1"
    return ""


def _all_imports() -> list[Import]:
    found: list[Import] = []
    for module, path, tree in _sources():
        found.extend(_imports_of(module, tree, is_package=path.name == "__init__.py"))
    return found


def wrong_way(imports: list[Import]) -> list[str]:
    """Every import that runs up a floor or sideways between two nodes."""
    bad = []
    for imp in imports:
        src, dst = _floor(imp.module), _floor(imp.target)
        if not dst or src == "roof" or src == dst:
            continue
        if (
            dst == "roof"
            or (src == "floor1" and dst != "floor1")
            or (src != "floor1" and dst != "floor1")
        ):
            bad.append(f"{imp.module}:{imp.line} imports {imp.target} ({src} → {dst})")
    return bad


def cycles(imports: list[Import]) -> list[list[str]]:
    """Strongly connected components of more than one module in the project's import graph."""
    graph: dict[str, set[str]] = {}
    for imp in imports:
        if _floor(imp.target) and _is_project_module(imp.target) and imp.target != imp.module:
            # A package's __init__ importing its own submodules is not a cycle of design.
            if imp.target.startswith(imp.module + "."):
                continue
            graph.setdefault(imp.module, set()).add(imp.target)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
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


def _is_pure(module: str) -> bool:
    return any(module == p or module.startswith(p + ".") for p in PURE)


def impure(sources: list[tuple[str, Path, ast.Module]]) -> list[str]:
    """I/O, Zenoh, rerun or a wall clock in pure code."""
    bad = []
    for module, path, tree in sources:
        if not _is_pure(module):
            continue
        for imp in _imports_of(module, tree, is_package=path.name == "__init__.py"):
            if imp.target.split(".")[0] in IO_MODULES:
                bad.append(f"{module}:{imp.line} imports {imp.target}")
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Name)
                and node.func.id in IO_CALLS
            ):
                bad.append(f"{module}:{node.lineno} calls {node.func.id}()")
            if (
                isinstance(node, ast.Attribute)
                and isinstance(node.value, ast.Name)
                and node.value.id == "time"
                and node.attr not in STOPWATCH
            ):
                bad.append(f"{module}:{node.lineno} reads the clock (time.{node.attr})")
            if isinstance(node, ast.ImportFrom) and node.module == "time":
                names = {a.name for a in node.names} - STOPWATCH
                if names:
                    bad.append(f"{module}:{node.lineno} imports time.{sorted(names)[0]}")
    return bad


def hidden(imports: list[Import]) -> list[str]:
    """Imports inside functions that are not an optional heavy dependency."""
    return [
        f"{imp.module}:{imp.line} imports {imp.target} inside a function"
        for imp in imports
        if imp.in_function and imp.target.split(".")[0] not in LAZY_OK and imp.target not in LAZY_OK
    ]


@pytest.fixture(scope="module")
def imports() -> list[Import]:
    return _all_imports()


def test_arrows_only_run_down(imports: list[Import]) -> None:
    assert wrong_way(imports) == []


def test_no_import_cycles(imports: list[Import]) -> None:
    assert cycles(imports) == []


def test_pure_code_does_no_io() -> None:
    assert impure(list(_sources())) == []


def test_imports_sit_at_the_top(imports: list[Import]) -> None:
    assert hidden(imports) == []


# The checks themselves, on planted code: each must fail on what it exists to catch.
def _planted(module: str, source: str) -> list[Import]:
    return list(_imports_of(module, ast.parse(source), is_package=False))


@pytest.mark.parametrize(
    ("module", "source"),
    [
        ("agent.control.tracking", "from world.sim import WorldModel\n"),  # node → node
        ("agent.node", "import hw_adapter.mapping\n"),  # node → node
        ("swarm.scenario", "import agent.control.controller\n"),  # floor 1 → node
        ("world.node", "from swarm.app import cli\n"),  # node → roof
        ("swarm.messages", "from swarm.app.cli import main\n"),  # floor 1 → roof
        ("dashboards.plots", "def f():\n    from hw_adapter import mapping\n"),  # hidden, too
    ],
)
def test_a_planted_wrong_way_import_is_caught(module: str, source: str) -> None:
    assert wrong_way(_planted(module, source))


def test_allowed_arrows_pass() -> None:
    ok = "import numpy\nfrom swarm.messages import Odom\nfrom agent.control import qp\n"
    assert wrong_way(_planted("agent.node", ok)) == []
    assert wrong_way(_planted("swarm.app.cli", "from world.node import main\n")) == []


def test_a_planted_cycle_is_caught() -> None:
    planted = [
        Import("swarm.messages", "swarm.keys", 1, False),
        Import("swarm.keys", "swarm.session", 1, False),
        Import("swarm.session", "swarm.messages", 1, False),
    ]
    assert cycles(planted) == [["swarm.keys", "swarm.messages", "swarm.session"]]


def test_planted_io_in_pure_code_is_caught(tmp_path: Path) -> None:
    source = "import zenoh\nimport time\n\ndef step():\n    print(time.time())\n"
    found = impure([("agent.control.qp", tmp_path / "qp.py", ast.parse(source))])
    assert len(found) == 3, found  # the zenoh import, print() and the wall clock
    stopwatch = "import time\n\ndef step():\n    return time.perf_counter()\n"
    assert impure([("agent.control.qp", tmp_path / "qp.py", ast.parse(stopwatch))]) == []


def test_a_hidden_project_import_is_caught() -> None:
    assert hidden(_planted("swarm.app.cli", "def main():\n    from world.node import run\n"))
    assert hidden(_planted("dashboards.node", "def main():\n    import rerun\n")) == []
