"""heeltoe_dynamics' modules import each other without cycles (read from their source)."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "heeltoe_dynamics"


def _local_imports(path: Path) -> set[str]:
    """Names of the package's modules that ``path`` imports, at any depth of its code."""
    modules = {module.stem for module in PACKAGE.glob("*.py")}
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level == 1 and node.module:
                found.add(node.module.split(".")[0])
            elif node.level == 1:
                found.update(alias.name for alias in node.names)
            elif node.module and node.module.startswith("heeltoe_dynamics."):
                found.add(node.module.split(".")[1])
        elif isinstance(node, ast.Import):
            found.update(alias.name.split(".")[1] for alias in node.names if alias.name.startswith("heeltoe_dynamics."))
    return found & modules


def test_no_import_cycle() -> None:
    graph = {path.stem: _local_imports(path) for path in PACKAGE.glob("*.py")}
    assert "derivation" in graph["codegen"]  # the graph is read: codegen generates from derivation
    state: dict[str, str] = {}

    def visit(module: str, trail: list[str]) -> None:
        state[module] = "open"
        for imported in sorted(graph[module]):
            assert state.get(imported) != "open", " -> ".join(trail + [module, imported])
            if imported not in state:
                visit(imported, trail + [module])
        state[module] = "done"

    for module in sorted(graph):
        if module not in state:
            visit(module, [])
