"""The file-level import graph of ``imubench/`` and ``baselines/``: cycles, private uses, upward imports.

Run from the repository root (stdlib only, nothing is imported from the packages themselves)::

    python tools/import_graph.py            # the report
    python tools/import_graph.py --json     # the same, machine-readable
    python tools/import_graph.py --edges    # every edge, one per line

What it counts:

- an *edge* A → B for every ``import``/``from … import`` in file A that names module B (imports inside
  functions count too: a deferred import hides a cycle, it does not remove it; imports under
  ``if TYPE_CHECKING:`` do not, they never run). ``from pkg import name`` is an edge to ``pkg.name`` when
  that is a module of the tree, else to ``pkg`` itself. A package's ``__init__`` is not implied by importing
  one of its modules (the question is which file needs which);
- *cycles*: the strongly connected components of that graph with more than one file, and self-edges;
- *private uses*: a ``_name`` of another module taken by ``from mod import _name`` or ``mod._name``; a
  private *module* (``pkg/_common.py``) is private to its package, so its siblings may import it;
- *upward imports*: a file of an earlier stage of the flow importing a file of a later one (:data:`STAGES`);
- *flat modules*: the ``.py`` files directly in ``imubench/`` besides ``__init__.py``.
"""

from __future__ import annotations

import argparse
import ast
import json
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

ROOTS = ("imubench", "baselines")

#: The stages of the flow, earliest first; a module may import its own stage and earlier ones, never a later one.
#: Matched by the longest dotted prefix; the foundation modules directly in ``imubench/`` (errors, paths, io,
#: rotations*, metrics, scoring, paper, ...) are below every stage and take no part in the check. ``results``
#: (the record types: identity, predictions files, the result schema) sits below the harness that fills them;
#: the gymnasium view of a trial (``envs``) uses the estimator contract and the skeleton picture, and only the
#: studies and benchmarks use it, so it sits above both.
STAGES: tuple[tuple[str, ...], ...] = (
    ("imubench.data",),
    ("imubench.body",),
    ("imubench.estimators",),
    ("imubench.results",),
    ("imubench.harness",),
    ("imubench.leaderboard",),
    ("imubench.plots",),
    ("imubench.envs",),
    ("imubench.training",),
    ("imubench.bench", "imubench.studies", "imubench.site", "baselines"),
    ("imubench.cli",),
)


@dataclass(frozen=True)
class Import:
    """One imported module (and the names taken from it) at one line of one file."""

    source: str
    target: str
    names: tuple[str, ...]
    line: int


@dataclass
class Graph:
    """Every module of the tree and the imports between them."""

    modules: dict[str, Path]
    packages: set[str]
    imports: list[Import] = field(default_factory=list)

    def edges(self) -> dict[str, set[str]]:
        out: dict[str, set[str]] = {m: set() for m in self.modules}
        for imp in self.imports:
            out[imp.source].add(imp.target)
        return out


def module_name(root: Path, path: Path) -> str:
    """``imubench/data/__init__.py`` → ``imubench.data``; ``imubench/io.py`` → ``imubench.io``."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def discover(root: Path, tops: Iterable[str] = ROOTS) -> Graph:
    """Every ``.py`` file under the given top-level folders of ``root``."""
    modules: dict[str, Path] = {}
    packages: set[str] = set()
    for top in tops:
        for path in sorted((root / top).rglob("*.py")):
            if "__pycache__" in path.parts:
                continue
            name = module_name(root, path)
            modules[name] = path
            if path.name == "__init__.py":
                packages.add(name)
    return Graph(modules, packages)


def _type_checking_block(node: ast.AST) -> bool:
    if not isinstance(node, ast.If):
        return False
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _walk_runtime(tree: ast.AST) -> Iterator[ast.AST]:
    """Every node except those inside ``if TYPE_CHECKING:`` (whose imports never run)."""
    stack = [tree]
    while stack:
        node = stack.pop()
        yield node
        for child in ast.iter_child_nodes(node):
            if _type_checking_block(child):
                stack.extend(child.orelse)
            else:
                stack.append(child)


def _absolute(graph: Graph, source: str, module: str | None, level: int) -> str:
    if level == 0:
        return module or ""
    package = source if source in graph.packages else source.rpartition(".")[0]
    base = package.split(".")
    if level > 1:
        base = base[: len(base) - (level - 1)]
    return ".".join(base + ([module] if module else []))


def _known(graph: Graph, name: str) -> str | None:
    """The deepest module of the tree that ``name`` (dotted) names or lies in."""
    while name:
        if name in graph.modules:
            return name
        name = name.rpartition(".")[0]
    return None


def parse(graph: Graph) -> dict[str, dict[str, str]]:
    """Fill ``graph.imports``; return, per file, the local aliases bound to modules of the tree."""
    aliases: dict[str, dict[str, str]] = {}
    for source, path in graph.modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        local: dict[str, str] = {}
        for node in _walk_runtime(tree):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    target = _known(graph, alias.name)
                    if target is None:
                        continue
                    graph.imports.append(Import(source, target, (), node.lineno))
                    if alias.asname:
                        local[alias.asname] = target
            elif isinstance(node, ast.ImportFrom):
                base = _absolute(graph, source, node.module, node.level)
                for alias in node.names:
                    full = f"{base}.{alias.name}"
                    if full in graph.modules:  # from pkg import submodule
                        graph.imports.append(Import(source, full, (), node.lineno))
                        local[alias.asname or alias.name] = full
                        continue
                    target = _known(graph, base)
                    if target is not None:
                        graph.imports.append(Import(source, target, (alias.name,), node.lineno))
        aliases[source] = local
    return aliases


def cycles(graph: Graph) -> list[list[str]]:
    """The strongly connected components with more than one module (and self-importing modules), sorted."""
    edges = graph.edges()
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    found: list[list[str]] = []
    counter = 0

    def visit(start: str) -> None:  # Tarjan's algorithm, iterative so deep graphs cannot overflow
        nonlocal counter
        work = [(start, iter(sorted(edges[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(edges[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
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
                if len(component) > 1 or node in edges[node]:
                    found.append(sorted(component))

    for module in sorted(edges):
        if module not in index:
            visit(module)
    return sorted(found)


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _module_private_to(module: str) -> str | None:
    """The package a private module (``pkg._common``) belongs to; None for a public module."""
    parts = module.split(".")
    for i, part in enumerate(parts):
        if _private(part):
            return ".".join(parts[:i])
    return None


def private_uses(graph: Graph, aliases: dict[str, dict[str, str]]) -> list[str]:
    """Every use of another module's ``_private`` name or of a private module from outside its package."""
    uses: set[str] = set()
    for imp in graph.imports:
        owner = _module_private_to(imp.target)
        if owner is not None and not (imp.source == owner or imp.source.startswith(owner + ".")):
            uses.add(f"{graph.modules[imp.source]}:{imp.line}: imports private module {imp.target}")
        for name in imp.names:
            if _private(name) and imp.target != imp.source:
                uses.add(f"{graph.modules[imp.source]}:{imp.line}: {imp.target}.{name}")
    for source, path in graph.modules.items():
        local = aliases[source]
        if not local:
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in _walk_runtime(tree):
            if (
                isinstance(node, ast.Attribute)
                and _private(node.attr)
                and isinstance(node.value, ast.Name)
                and node.value.id in local
                and local[node.value.id] != source
            ):
                target = local[node.value.id]
                if f"{target}.{node.attr}" in graph.modules:
                    continue  # a private submodule reached by attribute: counted at its import
                uses.add(f"{path}:{node.lineno}: {target}.{node.attr}")
    return sorted(uses)


def stage_of(module: str) -> int | None:
    """The index in :data:`STAGES` of the module's stage, by longest prefix; None outside every stage."""
    best: tuple[int, int] | None = None
    for i, prefixes in enumerate(STAGES):
        for prefix in prefixes:
            inside = module == prefix or module.startswith(prefix + ".")
            if inside and (best is None or len(prefix) > best[1]):
                best = (i, len(prefix))
    return None if best is None else best[0]


def upward_imports(graph: Graph) -> list[str]:
    """Every import from a module of an earlier stage to one of a later stage."""
    found: set[str] = set()
    for imp in graph.imports:
        a, b = stage_of(imp.source), stage_of(imp.target)
        if a is not None and b is not None and b > a:
            found.add(f"{graph.modules[imp.source]}:{imp.line}: {imp.source} → {imp.target}")
    return sorted(found)


def flat_modules(root: Path) -> list[str]:
    """The ``.py`` files directly in ``imubench/`` (``__init__.py`` excluded)."""
    return sorted(p.name for p in (root / "imubench").glob("*.py") if p.name != "__init__.py")


def report(root: Path) -> dict[str, object]:
    """The measured figures of the tree under ``root``."""
    graph = discover(root)
    aliases = parse(graph)
    return {
        "modules": len(graph.modules),
        "edges": sum(len(t) for t in graph.edges().values()),
        "cycles": cycles(graph),
        "private_uses": private_uses(graph, aliases),
        "upward_imports": upward_imports(graph),
        "flat_modules": flat_modules(root),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, default=Path(__file__).resolve().parent.parent)
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument("--edges", action="store_true", help="print every edge A -> B")
    args = parser.parse_args(argv)
    if args.edges:
        graph = discover(args.root)
        parse(graph)
        for source, targets in sorted(graph.edges().items()):
            for target in sorted(targets):
                print(f"{source} -> {target}")
        return 0
    result = report(args.root)
    if args.json:
        print(json.dumps(result, indent=2, ensure_ascii=False))
        return 0
    print(f"{result['modules']} modules, {result['edges']} import edges (imubench/, baselines/)")
    flow = " → ".join("/".join(p.split(".")[-1] for p in stage) for stage in STAGES)
    for key, title in (
        ("cycles", "import cycles"),
        ("private_uses", "uses of another module's _private names"),
        ("upward_imports", f"upward imports ({flow})"),
    ):
        items = result[key]
        print(f"\n{len(items)} {title}")
        for item in items:
            print("  " + (" ↔ ".join(item) if isinstance(item, list) else item))
    flat = result["flat_modules"]
    print(f"\n{len(flat)} flat modules directly in imubench/: {', '.join(flat)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
