"""The modules of redqp import each other without circles (module-level imports, as Python runs them)."""

from __future__ import annotations

import ast
from graphlib import CycleError, TopologicalSorter
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"


def _module(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _runtime_imports(tree: ast.Module, modules: set[str]) -> set[str]:
    """The redqp modules a module imports when it is loaded: its top level, outside ``if TYPE_CHECKING``."""
    found: set[str] = set()
    nodes: list[ast.stmt] = list(tree.body)
    while nodes:
        node = nodes.pop()
        if isinstance(node, ast.If):
            if "TYPE_CHECKING" not in ast.unparse(node.test):
                nodes.extend(node.body + node.orelse)
        elif isinstance(node, ast.Try):
            nodes.extend(node.body + node.orelse + node.finalbody + [s for h in node.handlers for s in h.body])
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name in modules)
        elif isinstance(node, ast.ImportFrom) and node.module in modules:
            subs = {f"{node.module}.{a.name}" for a in node.names} & modules
            found.update(subs if len(subs) == len(node.names) else {node.module, *subs})
    return found


def test_the_module_level_import_map_has_no_circles() -> None:
    """A circle of module-level imports works only in some import orders; redqp has none."""
    paths = {_module(p): p for p in SRC.rglob("*.py")}
    graph = {m: _runtime_imports(ast.parse(p.read_text(encoding="utf-8")), set(paths)) - {m} for m, p in paths.items()}
    assert graph["redqp.results.execute"] >= {"redqp.results.batched"}  # the map sees imports
    try:
        TopologicalSorter(graph).prepare()
    except CycleError as exc:
        raise AssertionError(f"import circle: {' -> '.join(exc.args[1])}") from None
