"""The layers of redqp: data flows one way, nothing lower imports anything higher, no circles.

The import graph is read statically with :mod:`ast` from ``src/redqp``: every ``import`` and
``from … import`` of a redqp module, at module level (as Python runs it on load) and inside
functions (as it runs on first call). Imports under ``if TYPE_CHECKING:`` are kept apart: they
never run, so they cannot make a circle at run time, but they are listed.

An import of ``redqp.a.b`` from outside the package ``redqp.a`` also runs ``redqp/a/__init__.py``
first, so it is an edge to ``redqp.a`` as well.

The checks:

- no strongly connected component (circle) of run-time imports;
- no module of a lower layer imports one of a higher layer (:data:`LAYERS`, the order the README's
  "Architecture" section lists);
- an import of a redqp module inside a function carries a comment on that line or the one above
  it, or on the comment above its block of imports, saying why it is deferred (``# lazy: …``).

``python tests/test_architecture.py`` prints the counts and every finding.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"

#: The layers of redqp, lowest first: a module's layer is the first name under ``redqp``
#: (``redqp.robots.model`` is in ``robots``; the package ``redqp`` itself is the flat API, ``api``;
#: ``python -m redqp`` is the command line, ``cli``). A module may import its own layer and lower
#: ones. The README's "Architecture" section lists the same names in the same order.
LAYERS: tuple[str, ...] = (
    "status",
    "errors",
    "version",
    "interrupts",
    "atomic",
    "numerics",
    "identity",
    "registry",
    "robots",
    "collision",
    "costs",
    "trajectories",
    "resolvers",
    "controllers",
    "simulation",
    "batched",
    "config",
    "plugins",
    "compose",
    "experiments",
    "results",
    "execution",
    "render",
    "report",
    "bench",
    "api",
    "progress",
    "cli",
)

#: The mark of a function-local import that says why it is deferred.
LAZY = re.compile(r"#\s*lazy:\s*\S")


@dataclass(frozen=True)
class Import:
    """One import of a redqp module by another.

    Attributes:
        source: the importing module (dotted name).
        target: the imported module (dotted name).
        line: the import's line in the source file.
        local: whether it sits inside a function (it runs on the first call, not on load).
        typing: whether it sits under ``if TYPE_CHECKING:`` (it never runs).
        reason: whether a ``# lazy: …`` comment on it or above its block of imports says why it is deferred.
    """

    source: str
    target: str
    line: int
    local: bool
    typing: bool
    reason: bool


def module_name(path: Path) -> str:
    """The dotted module name of a file under ``src`` (a package is named by its ``__init__.py``)."""
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    """Every module of redqp, by dotted name."""
    return {module_name(path): path for path in sorted((SRC / "redqp").rglob("*.py"))}


def layer(module: str) -> str:
    """The layer of a module (see :data:`LAYERS`)."""
    parts = module.split(".")
    if len(parts) == 1:
        return "api"
    return "cli" if parts[1] == "__main__" else parts[1]


def _targets(node: ast.Import | ast.ImportFrom, source: str, known: set[str]) -> set[str]:
    """The redqp modules one import statement loads, packages run on the way included."""
    named: set[str] = set()
    if isinstance(node, ast.Import):
        named = {alias.name for alias in node.names if alias.name in known}
    else:
        base = node.module or ""
        if node.level:  # a relative import: resolved against the importing module's package
            package = source.split(".")
            if not (SRC / Path(*package) / "__init__.py").exists():
                package = package[:-1]
            package = package[: len(package) - node.level + 1]
            base = ".".join([*package, base] if base else package)
        if base in known:
            subs = {f"{base}.{alias.name}" for alias in node.names} & known
            named = subs if len(subs) == len(node.names) else {base, *subs}
    loaded = set(named)
    for target in named:  # redqp/a/__init__.py runs before redqp.a.b unless the importer is inside redqp.a
        parts = target.split(".")
        for cut in range(2, len(parts)):
            package = ".".join(parts[:cut])
            if not (source == package or source.startswith(package + ".")):
                loaded.add(package)
    return loaded - {source}


def _walk(node: ast.AST, local: bool, typing: bool) -> Iterator[tuple[ast.Import | ast.ImportFrom, bool, bool]]:
    """Every import statement in ``node``, with whether it is function-local and typing-only."""
    if isinstance(node, ast.Import | ast.ImportFrom):
        yield node, local, typing
        return
    if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
        for child in node.body:
            yield from _walk(child, local, True)
        for child in node.orelse:
            yield from _walk(child, local, typing)
        return
    inner = local or isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda)
    for child in ast.iter_child_nodes(node):
        yield from _walk(child, inner, typing)


def imports() -> list[Import]:
    """Every import of a redqp module by a redqp module."""
    found = modules()
    known = set(found)
    edges = []
    for source, path in found.items():
        text = path.read_text(encoding="utf-8")
        lines = text.splitlines()
        statements = list(_walk(ast.parse(text), False, False))
        import_lines = {
            n for node, _, _ in statements for n in range(node.lineno, (node.end_lineno or node.lineno) + 1)
        }
        for node, local, typing in statements:
            for target in sorted(_targets(node, source, known)):
                reason = _reason(lines, import_lines, node)
                edges.append(Import(source, target, node.lineno, local, typing, reason))
    return edges


def _reason(lines: list[str], import_lines: set[int], node: ast.stmt) -> bool:
    """Whether ``# lazy: …`` is on the statement's lines or the comment above its block of imports."""
    own = lines[node.lineno - 1 : node.end_lineno or node.lineno]
    if any(LAZY.search(line) for line in own):
        return True
    above = node.lineno - 1
    while above in import_lines:  # the block of imports this one belongs to
        above -= 1
    while above >= 1 and lines[above - 1].strip().startswith("#"):
        if LAZY.search(lines[above - 1]):
            return True
        above -= 1
    return False


def circles(edges: list[Import]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm), each sorted."""
    graph: dict[str, set[str]] = {}
    for edge in edges:
        graph.setdefault(edge.source, set()).add(edge.target)
        graph.setdefault(edge.target, set())
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in sorted(graph[node]):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                components.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return sorted(components)


def upward(edges: list[Import]) -> list[Import]:
    """The imports of a module of a higher layer by one of a lower layer."""
    rank = {name: position for position, name in enumerate(LAYERS)}
    return [edge for edge in edges if rank[layer(edge.target)] > rank[layer(edge.source)]]


def unexplained_local(edges: list[Import]) -> list[Import]:
    """The function-local run-time imports of redqp modules without a ``# lazy: …`` reason."""
    return [edge for edge in edges if edge.local and not edge.typing and not edge.reason]


def _runtime(edges: list[Import]) -> list[Import]:
    return [edge for edge in edges if not edge.typing]


def _show(edge: Import) -> str:
    """One edge in words."""
    kind = "typing" if edge.typing else "local" if edge.local else "module"
    return f"{edge.source} -> {edge.target} (line {edge.line}, {kind})"


def test_every_module_has_a_layer() -> None:
    """Each module's first name under ``redqp`` is one of :data:`LAYERS`."""
    assert sorted({layer(name) for name in modules()} - set(LAYERS)) == []


def test_the_readme_lists_the_layers_in_order() -> None:
    """The README's "Architecture" block names the layers of :data:`LAYERS`, in that order."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Architecture", 1)[1].split("\n## ", 1)[0]
    block = section.split("```", 2)[1]
    listed = [m.group(1) for m in re.finditer(r"^(\w+)(?:\.py|/)\s", block, flags=re.MULTILINE)]
    assert tuple(listed) == LAYERS
    assert "tests/test_architecture.py" in section


def test_the_graph_sees_every_kind_of_import() -> None:
    """The reader finds module-level, package and typing-only imports (a blind reader would pass)."""
    edges = imports()
    seen = {(edge.source, edge.target, edge.typing) for edge in edges}
    assert ("redqp.execution.execute", "redqp.execution.batched", False) in seen
    assert ("redqp.robots", "redqp.robots.model", False) in seen
    assert ("redqp.cli", "redqp.results", False) in seen  # redqp/results/__init__.py runs first
    assert any(edge.source == "redqp" and edge.typing for edge in edges)


def test_the_circle_finder_finds_circles() -> None:
    """Two modules importing each other are one circle; a chain is none."""
    pair = [Import("redqp.a", "redqp.b", 1, False, False, False), Import("redqp.b", "redqp.a", 1, True, False, True)]
    assert circles(pair) == [["redqp.a", "redqp.b"]]
    assert circles(pair[:1]) == []


def test_an_upward_import_and_an_unexplained_deferral_are_found() -> None:
    """``status`` importing ``cli`` runs upward; a function-local import needs ``# lazy: …`` above its block."""
    assert upward([Import("redqp.status", "redqp.cli", 1, False, True, False)])
    assert not upward([Import("redqp.cli", "redqp.status", 1, False, False, False)])
    text = "def f():\n    # lazy: a reason\n    import redqp.a\n    import redqp.b\n\n    import redqp.c\n"
    body = ast.parse(text).body[0]
    assert isinstance(body, ast.FunctionDef)
    lines, spans = text.splitlines(), {3, 4, 6}
    assert [_reason(lines, spans, node) for node in body.body] == [True, True, False]


def test_no_run_time_import_circles() -> None:
    """No two redqp modules reach each other through run-time imports, local or module-level."""
    assert circles(_runtime(imports())) == []


def test_no_upward_imports() -> None:
    """No module of a lower layer imports a higher one, at run time or for type checking."""
    assert [_show(edge) for edge in upward(imports())] == []


def test_function_local_imports_say_why() -> None:
    """An import of a redqp module inside a function says why it is deferred (``# lazy: …``)."""
    assert [_show(edge) for edge in unexplained_local(imports())] == []


def test_the_command_line_defers_what_it_says_it_defers() -> None:
    """``redqp.cli`` loads no MuJoCo at import: its handlers' deferred imports say so (``# lazy: …``)."""
    code = "import sys, redqp.cli; print(sorted({'mujoco', 'matplotlib'} & set(sys.modules)))"
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert loaded.stdout.strip() == "[]"


def _statements(edges: list[Import]) -> dict[tuple[str, int], list[Import]]:
    """The edges grouped by import statement (one statement may load a package and its module)."""
    grouped: dict[tuple[str, int], list[Import]] = {}
    for edge in edges:
        grouped.setdefault((edge.source, edge.line), []).append(edge)
    return grouped


def main() -> None:
    """Print the counts and every finding of the checks (counts are of import statements)."""
    edges = imports()
    runtime = _runtime(edges)
    found = circles(runtime)
    typing_circles = [c for c in circles(edges) if c not in found]
    findings = {
        "upward imports": _statements(upward(edges)),
        "function-local imports of redqp modules": _statements([e for e in runtime if e.local]),
        "  of which without a reason": _statements(unexplained_local(edges)),
    }
    typing_only = len(_statements(edges)) - len(_statements(runtime))
    print(
        f"{len(modules())} modules; {len(_statements(runtime))} run-time, {typing_only} typing-only import statements"
    )
    print(f"run-time circles: {len(found)}")
    for component in found:
        print("  " + " ".join(component))
    print(f"circles through typing-only imports (allowed): {len(typing_circles)}")
    for component in typing_circles:
        print("  " + " ".join(component))
    for title, grouped in findings.items():
        print(f"{title}: {len(grouped)}")
        for (source, line), group in grouped.items():
            kind = "typing" if group[0].typing else "local" if group[0].local else "module"
            targets = ", ".join(edge.target for edge in group)
            print(f"    {source}:{line} ({kind}) -> {targets}")


if __name__ == "__main__":
    main()
