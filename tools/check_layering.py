"""The import contract of the tree (docs/architecture.md), checked over the source with ``ast``: no dependency
beyond the standard library, nothing imported or run.

* **Layers.** Each package imports only the DeDer packages below it: deder_msgs_py only deder_interfaces;
  deder_task and deder_pretrained only deder_msgs_py; deder_ros_common only deder_msgs_py and
  deder_interfaces; a node package (deder_kg_node, deder_reasoner_node, deder_planner_node) only
  deder_task, deder_msgs_py, deder_ros_common, deder_pretrained and deder_interfaces, never another node
  package nor deder_training; deder_bringup (its launch files) only deder_ros_common. training and
  benchmarks may import everything. Third-party and standard-library imports are not restricted.
* **No import cycle** between the repository's modules: every import counts, at module level or inside a
  function; each strongly connected component of more than one module is reported.
* **Unique module names**: no two non-test modules under src/, training/, benchmarks/ and tools/ share a
  basename (``__init__.py``, ``setup.py`` and launch files aside).
* **Short files**: no non-test ``.py`` file over ``MAX_LINES`` lines, no ``*_node.py`` over
  ``MAX_NODE_LINES`` (``node_length_violations``, checked on its own).

Test files (under a ``test/`` or ``tests/`` folder, ``test_*.py``, ``conftest.py``) are exempt from every
rule. Each violation names a file and a line. ``python tools/check_layering.py [ROOT]`` prints them and
exits 1 when there is any; ``make lint`` runs ``tests/test_layering.py``, which asserts there are none.
"""

from __future__ import annotations

import ast
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

MAX_LINES = 350
MAX_NODE_LINES = 150
SOURCE_DIRS = ("src", "training", "benchmarks", "tools")
NODE_PACKAGES = ("deder_kg_node", "deder_reasoner_node", "deder_planner_node")
_NODE_MAY_IMPORT = frozenset({"deder_task", "deder_msgs_py", "deder_ros_common", "deder_pretrained", "deder_interfaces"})
#: the DeDer packages each package may import besides itself (None: any)
ALLOWED: dict[str, frozenset[str] | None] = {
    "deder_interfaces": frozenset(),
    "deder_msgs_py": frozenset({"deder_interfaces"}),
    "deder_task": frozenset({"deder_msgs_py"}),
    "deder_pretrained": frozenset({"deder_msgs_py"}),
    "deder_ros_common": frozenset({"deder_msgs_py", "deder_interfaces"}),
    **{name: _NODE_MAY_IMPORT for name in NODE_PACKAGES},
    "deder_bringup": frozenset({"deder_ros_common"}),
    "deder_training": None,
    "benchmarks": None,
    "tools": None,
}
_EXEMPT_NAMES = frozenset({"__init__.py", "setup.py"})


@dataclass(frozen=True, order=True)
class Violation:
    """One broken rule: the file (relative to the root), the line and what is wrong."""

    path: str
    line: int
    message: str

    def __str__(self) -> str:
        return f"{self.path}:{self.line}: {self.message}"


@dataclass(frozen=True)
class Source:
    """A non-test ``.py`` file: its path relative to the root, the package it belongs to (a ``deder_*``
    package, ``benchmarks`` or ``tools``) and its dotted module name (None for a script or launch file)."""

    path: Path
    rel: str
    package: str
    module: str | None


def is_test(rel: Path) -> bool:
    """Whether the file at ``rel`` is a test file (exempt from every rule)."""
    return bool({"test", "tests"} & set(rel.parts[:-1])) or rel.name.startswith("test_") or rel.name == "conftest.py"


def is_launch(rel: Path) -> bool:
    """Whether the file at ``rel`` is a ROS launch file."""
    return rel.name.endswith(".launch.py") or "launch" in rel.parts[:-1]


def sources(root: Path) -> list[Source]:
    """Every non-test ``.py`` file of the source folders, sorted by path."""
    out = []
    for top in SOURCE_DIRS:
        for path in sorted((root / top).rglob("*.py")):
            rel = path.relative_to(root)
            if is_test(rel) or any(part.startswith(".") or part in ("build", "__pycache__") for part in rel.parts):
                continue
            parts = rel.parts
            package, module = top, None
            if top == "src" and len(parts) >= 3:
                package = parts[1]
                inner = parts[2:]  # <pkg>/<pkg>/x/y.py is module <pkg>.x.y
                if inner[0] == package and len(inner) > 1:
                    module = ".".join([*inner[:-1], Path(inner[-1]).stem])
            elif top == "training" and len(parts) >= 3 and parts[1] == "deder_training":
                package = "deder_training"
                module = ".".join([*parts[1:-1], Path(parts[-1]).stem])
            if module is not None and module.endswith(".__init__"):
                module = module[: -len(".__init__")]
            out.append(Source(path, rel.as_posix(), package, module))
    return out


def _imports(tree: ast.AST, module: str | None, is_package: bool) -> Iterator[tuple[int, str, tuple[str, ...]]]:
    """(line, imported module, names imported from it) for every import, at any depth; a relative import
    resolved against ``module``."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name, ()
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                if module is None:
                    continue
                anchor = module.split(".")
                if not is_package:
                    anchor = anchor[:-1]
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join([*anchor, *([base] if base else [])])
            yield node.lineno, base, tuple(alias.name for alias in node.names)


def _parse(source: Source) -> ast.AST:
    return ast.parse(source.path.read_text(encoding="utf-8"), filename=source.rel)


def layer_violations(files: Iterable[Source]) -> list[Violation]:
    """Imports of a DeDer package that the importing package may not use (``ALLOWED``)."""
    out = []
    for source in files:
        allowed = ALLOWED.get(source.package, frozenset())
        if allowed is None:
            continue
        is_package = source.path.name == "__init__.py"
        for line, target, _ in _imports(_parse(source), source.module, is_package):
            top = target.split(".")[0]
            if top.startswith("deder_") and top != source.package and top not in allowed:
                may = ", ".join(sorted(allowed)) or "no other DeDer package"
                out.append(Violation(source.rel, line, f"{source.package} imports {target} (it may import {may})"))
    return out


def import_graph(files: Iterable[Source]) -> dict[str, dict[str, list[tuple[str, int]]]]:
    """``{module: {imported module: [(file, line), ...]}}`` over the repository's modules; ``from a import
    b`` points at ``a.b`` when that is a module, else at ``a``."""
    files = [f for f in files if f.module is not None]
    known = {f.module for f in files}
    graph: dict[str, dict[str, list[tuple[str, int]]]] = {f.module: {} for f in files}
    for source in files:
        is_package = source.path.name == "__init__.py"
        for line, target, names in _imports(_parse(source), source.module, is_package):
            targets = [f"{target}.{n}" if f"{target}.{n}" in known else target for n in names] or [target]
            for name in targets:
                while name and name not in known:  # ``import a.b.c`` of a name inside a module
                    name = name.rpartition(".")[0]
                places = graph[source.module].setdefault(name, []) if name and name != source.module else None
                if places is not None and (source.rel, line) not in places:
                    places.append((source.rel, line))
    return graph


def strongly_connected(graph: dict[str, dict[str, object]]) -> list[list[str]]:
    """The strongly connected components of ``graph`` (Tarjan, iterative), each sorted, in sorted order."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, edges = work[-1]
            for nxt in edges:
                if nxt not in index:
                    index[nxt] = low[nxt] = len(index)
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(sorted(graph.get(nxt, ())))))
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == node:
                            break
                    out.append(sorted(component))
    return sorted(out)


def cycle_violations(files: Iterable[Source]) -> list[Violation]:
    """One violation per import line inside a strongly connected component of more than one module."""
    graph = import_graph(files)
    out = []
    for component in strongly_connected(graph):
        if len(component) < 2:
            continue
        members = set(component)
        cycle = " <-> ".join(component)
        for module in component:
            for target, places in sorted(graph[module].items()):
                if target in members:
                    out += [Violation(rel, line, f"import cycle: {module} imports {target} ({cycle})")
                            for rel, line in places]
    return out


def name_violations(files: Iterable[Source]) -> list[Violation]:
    """Every module whose basename another non-test module shares (``__init__.py``, ``setup.py`` and
    launch files aside), at line 1."""
    by_name: dict[str, list[str]] = {}
    for source in files:
        if source.path.name in _EXEMPT_NAMES or is_launch(Path(source.rel)):
            continue
        by_name.setdefault(source.path.name, []).append(source.rel)
    out = []
    for name, rels in sorted(by_name.items()):
        if len(rels) > 1:
            out += [Violation(rel, 1, f"module name {name} is also used by {', '.join(r for r in rels if r != rel)}")
                    for rel in rels]
    return out


def _length(source: Source) -> int:
    return len(source.path.read_text(encoding="utf-8").splitlines())


def length_violations(files: Iterable[Source], limit: int = MAX_LINES) -> list[Violation]:
    """Every non-test file over ``limit`` lines, at the first line past it."""
    return [Violation(s.rel, limit + 1, f"{_length(s)} lines (at most {limit})") for s in files if _length(s) > limit]


def node_length_violations(files: Iterable[Source], limit: int = MAX_NODE_LINES) -> list[Violation]:
    """Every ``*_node.py`` over ``limit`` lines, at the first line past it."""
    return length_violations([s for s in files if s.path.name.endswith("_node.py")], limit)


def check(root: Path) -> list[Violation]:
    """Every violation of the layers, cycles, names and the ``MAX_LINES`` limit under ``root``, sorted
    (the ``*_node.py`` limit is ``node_length_violations``)."""
    files = sources(root)
    return sorted(layer_violations(files) + cycle_violations(files) + name_violations(files)
                  + length_violations(files))


def main(argv: list[str] | None = None) -> int:
    """Print every violation under ROOT (default: this repository), the node files' length included;
    exit 1 when there is any."""
    args = sys.argv[1:] if argv is None else argv
    root = Path(args[0]) if args else Path(__file__).resolve().parents[1]
    found = sorted(check(root) + node_length_violations(sources(root)))
    for violation in found:
        print(violation)
    print(f"check_layering: {len(found)} violation(s)" if found else "check_layering: the layering holds")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
