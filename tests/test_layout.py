"""The layout's promises, read from the source: no import cycle between heeltoe's packages
or between its modules, every package imported at module level is declared in the
importer's package.xml, and the pattern server's package imports none of the optimiser's
heavy stack (DEAP, sympy, numba, MuJoCo).

The import graph is built with ``ast`` from every module of every heeltoe package (tests
excluded): an edge for each ``import``/``from ... import`` that names a heeltoe module,
wherever it stands (a function's lazy import is still an import that can close a cycle),
except under ``if TYPE_CHECKING:``, which never runs.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = sorted(path.parent.name for path in REPO.glob("heeltoe_*/setup.py"))

KNOWN_MODULE_CYCLES = {frozenset({"heeltoe_dynamics.codegen", "heeltoe_dynamics.derivation"})}
"""Module cycles issue 17 removes (codegen <-> derivation); each must still be a cycle, so
that the exemption is deleted with it."""


@dataclass(frozen=True)
class Import:
    importer: str
    imported: str
    module_level: bool


def module_name(path: Path) -> str:
    """heeltoe_x/heeltoe_x/ros/y.py -> heeltoe_x.ros.y; a package's __init__.py -> its name."""
    parts = path.relative_to(REPO).with_suffix("").parts[1:]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def source_modules() -> dict[str, Path]:
    modules = {}
    for package in PACKAGES:
        for path in (REPO / package / package).rglob("*.py"):
            modules[module_name(path)] = path
    return modules


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports_in(tree: ast.AST, module: str, is_package: bool, modules: dict[str, Path]) -> list[Import]:
    found: list[Import] = []

    def resolve(name: str) -> str | None:
        """The longest heeltoe module that ``name`` (a dotted path) is or lies in."""
        parts = name.split(".")
        for end in range(len(parts), 0, -1):
            candidate = ".".join(parts[:end])
            if candidate in modules:
                return candidate
        return None

    def visit(node: ast.AST, module_level: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                for other in child.orelse:
                    visit(other, module_level)
                continue
            inner_level = module_level and not isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            names: list[str] = []
            if isinstance(child, ast.Import):
                names = [alias.name for alias in child.names]
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    anchor = module.split(".") if is_package else module.split(".")[:-1]
                    anchor = anchor[:len(anchor) - (child.level - 1)]
                    base = ".".join(anchor + ([base] if base else []))
                names = [f"{base}.{alias.name}" for alias in child.names] + [base]
            for name in names:
                target = resolve(name)
                if target is not None and target != module:
                    found.append(Import(module, target, module_level))
            visit(child, inner_level)

    visit(tree, True)
    return found


def import_graph() -> list[Import]:
    modules = source_modules()
    edges: list[Import] = []
    for module, path in modules.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        edges += _imports_in(tree, module, path.name == "__init__.py", modules)
    return edges


def cycles(nodes: set[str], edges: set[tuple[str, str]]) -> list[set[str]]:
    """The strongly connected components of more than one node (Tarjan's algorithm)."""
    successors: dict[str, list[str]] = {node: [] for node in nodes}
    for source, target in edges:
        successors[source].append(target)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[set[str]] = []

    def connect(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for successor in successors[node]:
            if successor not in index:
                connect(successor)
                low[node] = min(low[node], low[successor])
            elif successor in on_stack:
                low[node] = min(low[node], index[successor])
        if low[node] == index[node]:
            component = set()
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.add(member)
                if member == node:
                    break
            if len(component) > 1:
                components.append(component)

    for node in sorted(nodes):
        if node not in index:
            connect(node)
    return components


def package_of(module: str) -> str:
    return module.split(".")[0]


def declared_dependencies(package: str) -> set[str]:
    root = ElementTree.parse(REPO / package / "package.xml").getroot()
    return {element.text.strip() for tag in ("depend", "exec_depend") for element in root.iter(tag)}


def test_the_import_graph_sees_every_package_and_the_known_edges():
    """The graph builder is checked on edges the sources certainly have, relative imports included."""
    edges = {(edge.importer, edge.imported) for edge in import_graph()}
    assert set(PACKAGES) >= {"heeltoe_ros", "heeltoe_planner", "heeltoe_dynamics", "heeltoe_patterns",
                             "heeltoe_recording", "heeltoe_optimizer", "heeltoe_bringup"}
    assert ("heeltoe_planner.ros.planner_node", "heeltoe_ros.qos") in edges
    assert ("heeltoe_dynamics.derivation", "heeltoe_dynamics.parameters") in edges  # from .parameters import
    assert ("heeltoe_bringup.main_job", "heeltoe_bringup.node_table") in edges


def test_no_cycle_between_packages():
    edges = {(package_of(edge.importer), package_of(edge.imported)) for edge in import_graph()}
    edges = {(source, target) for source, target in edges if source != target}
    assert cycles(set(PACKAGES), edges) == []


def test_no_cycle_between_modules():
    graph = import_graph()
    nodes = {edge.importer for edge in graph} | {edge.imported for edge in graph}
    found = {frozenset(component) for component in cycles(nodes, {(e.importer, e.imported) for e in graph})}
    assert found - KNOWN_MODULE_CYCLES == set(), "import cycles between modules"
    assert found >= KNOWN_MODULE_CYCLES, "a known cycle is gone: remove it from KNOWN_MODULE_CYCLES"


def test_module_level_imports_of_other_packages_are_declared_in_package_xml():
    undeclared = sorted({(package_of(edge.importer), package_of(edge.imported)) for edge in import_graph()
                         if edge.module_level and package_of(edge.importer) != package_of(edge.imported)
                         and package_of(edge.imported) not in declared_dependencies(package_of(edge.importer))})
    assert undeclared == []


HEAVY = ("deap", "sympy", "numba", "mujoco")


def test_the_pattern_package_imports_no_optimiser_stack():
    """In a fresh interpreter: every module of heeltoe_patterns (the server, the store, the
    controller trajectories, pattern_io) imported, and none of DEAP, sympy, numba, MuJoCo or
    the dynamics and optimiser packages came with them."""
    modules = sorted(name for name in source_modules() if package_of(name) == "heeltoe_patterns")
    assert "heeltoe_patterns.ros.pattern_server_node" in modules
    probe = ("import importlib, json, sys\n"
             f"for name in {modules!r}: importlib.import_module(name)\n"
             f"print(json.dumps(sorted(name for name in sys.modules if name.split('.')[0] in "
             f"{HEAVY + ('heeltoe_dynamics', 'heeltoe_optimizer')!r})))\n")
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout.strip().splitlines()[-1]) == []


def test_the_probe_would_see_a_heavy_import():
    """The same probe, on a module that does import sympy, reports it (the check can fail)."""
    probe = ("import importlib, json, sys\nimportlib.import_module('heeltoe_dynamics.derivation')\n"
             f"print(json.dumps(sorted(name for name in sys.modules if name in {HEAVY!r})))\n")
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert "sympy" in json.loads(result.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("package", PACKAGES)
def test_every_package_is_in_the_colcon_workspace_and_setup(package):
    """scripts/setup.sh builds the packages linked from ros2_ws/src and fingerprints the listed folders."""
    link = REPO / "ros2_ws" / "src" / package
    assert link.is_symlink() and link.resolve() == (REPO / package).resolve()
    assert f" {package} " in (REPO / "scripts" / "setup.sh").read_text()
