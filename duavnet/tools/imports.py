"""The import graph of duavnet: modules, edges, cycles and core-to-plugin imports.

``python -m duavnet.tools.imports`` reads every module of the installed packages
``duavnet``, ``duavnet.protocols``, ``duavnet.channels`` and ``duavnet.studies``
with :mod:`ast` (nothing is imported but the packages' locations) and prints:

* the modules, with their line counts;
* every edge ``A -> B`` (A imports B), marked ``top`` (at module level, run on
  import), ``lazy`` (inside a function or method, run when it is called) or
  ``type`` (under ``if TYPE_CHECKING:``, never run);
* the cycles: strongly connected components of the graph of ``top`` and ``lazy``
  edges (a lazy import does not fail at import time, but it still ties the two
  modules together, so it counts);
* the plugin imports: ``top`` or ``lazy`` edges from a core module (``duavnet``
  outside ``duavnet.protocols``/``duavnet.channels``) into the plugins, except
  the lazy imports of the registries' plugin loading (:data:`PLUGIN_LOADERS`).

Importing ``a.b.c`` first runs the package ``a.b``'s ``__init__``, so an edge to
``a.b.c`` also counts as an edge to the package ``a.b`` unless the importing
module is itself inside ``a.b`` (the root package ``duavnet`` is inside every
module's ancestry, so it is never added).

The exit status is 1 if there is a cycle or a plugin import, else 0.
"""

from __future__ import annotations

import argparse
import ast
import importlib.util
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

#: The packages whose modules make up the graph.
ROOTS = ("duavnet", "duavnet.protocols", "duavnet.channels", "duavnet.studies")
#: The plugin packages the core must reach only through the registries.
PLUGINS = ("duavnet.protocols", "duavnet.channels")
#: Modules whose lazy (function-level) imports of the plugins are the registries' plugin loading.
PLUGIN_LOADERS: frozenset[str] = frozenset({"duavnet.registry"})


@dataclass(frozen=True)
class Edge:
    """One import of a duavnet module by another.

    Attributes:
        src: Importing module.
        dst: Imported module (or the package whose ``__init__`` the import runs).
        kind: ``"top"``, ``"lazy"`` or ``"type"`` (see the module docstring).
        line: Line of the import statement in ``src``.
    """

    src: str
    dst: str
    kind: str
    line: int


def package_dirs(roots: Sequence[str] = ROOTS) -> dict[str, Path]:
    """Directory of each root package, found without importing it (its parent is imported).

    Args:
        roots: Dotted package names.

    Returns:
        Package name to its directory.
    """
    out = {}
    for name in roots:
        spec = importlib.util.find_spec(name)
        if spec is None or not spec.submodule_search_locations:
            raise SystemExit(f"duavnet.tools.imports: package {name} not found")
        out[name] = Path(next(iter(spec.submodule_search_locations)))
    return out


def discover(dirs: Mapping[str, Path]) -> dict[str, Path]:
    """Every module of the packages: dotted name to file (``__init__.py`` for a package).

    Args:
        dirs: Package name to its directory (:func:`package_dirs`).

    Returns:
        Module name to source file, sorted by name.
    """
    own = {d.resolve(): name for name, d in dirs.items()}
    mods: dict[str, Path] = {}
    for name, d in dirs.items():
        for f in sorted(d.rglob("*.py")):
            rel = f.relative_to(d)
            # a directory that is another root (protocols/ inside an installed duavnet/)
            if any((d / p).resolve() in own and (d / p).resolve() != d.resolve()
                   for p in rel.parents if str(p) != "."):
                continue
            if "__pycache__" in rel.parts:
                continue
            parts = list(rel.with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            mods[".".join([name, *parts])] = f
    return dict(sorted(mods.items()))


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.Module) -> Iterable[tuple[ast.Import | ast.ImportFrom, str]]:
    """Each import statement of a module with its kind (top, lazy, type)."""

    def walk(node: ast.AST, kind: str) -> Iterable[tuple[ast.Import | ast.ImportFrom, str]]:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                yield child, kind
            elif isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                yield from walk(child, "lazy" if kind == "top" else kind)
            elif isinstance(child, ast.If) and _is_type_checking(child.test):
                for stmt in child.body:
                    yield from walk(ast.Module(body=[stmt], type_ignores=[]), "type")
                for stmt in child.orelse:
                    yield from walk(ast.Module(body=[stmt], type_ignores=[]), kind)
            else:
                yield from walk(child, kind)

    return walk(tree, "top")


def _resolve(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    """The absolute module an ``ImportFrom`` names (relative imports resolved)."""
    if not node.level:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _known(name: str, mods: Mapping[str, Path]) -> str | None:
    """The longest prefix of ``name`` that is one of the modules, or None."""
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        prefix = ".".join(parts[:i])
        if prefix in mods:
            return prefix
    return None


def _ancestors(name: str) -> list[str]:
    parts = name.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts))]


def edges(mods: Mapping[str, Path]) -> list[Edge]:
    """Every import edge among the modules (see the module docstring for the rules).

    Args:
        mods: Module name to source file (:func:`discover`).

    Returns:
        Edges sorted by (src, dst, kind, line), one per import statement and target.
    """
    out: set[Edge] = set()
    for src, path in mods.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        is_pkg = path.name == "__init__.py"
        for node, kind in _imports(tree):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                base = _resolve(src, is_pkg, node)
                # `from pkg import sub` imports the module pkg.sub when there is one
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base
                           for a in node.names]
            for t in targets:
                dst = _known(t, mods)
                if dst is None or dst == src:
                    continue
                mine = set(_ancestors(src)) | ({src} if is_pkg else set())
                for d in [*(a for a in _ancestors(dst) if a in mods and a not in mine), dst]:
                    if d != src:
                        out.add(Edge(src, d, kind, node.lineno))
    return sorted(out, key=lambda e: (e.src, e.dst, e.kind, e.line))


def cycles(nodes: Iterable[str], es: Iterable[Edge]) -> list[list[str]]:
    """Strongly connected components of more than one module over the run-time edges.

    Args:
        nodes: Module names.
        es: Edges; ``type`` edges are left out.

    Returns:
        Each cycle's modules (sorted), the cycles sorted.
    """
    import networkx as nx

    graph = nx.DiGraph()
    graph.add_nodes_from(nodes)
    graph.add_edges_from((e.src, e.dst) for e in es if e.kind != "type")
    return sorted(sorted(c) for c in nx.strongly_connected_components(graph) if len(c) > 1)


def _in(name: str, packages: Iterable[str]) -> bool:
    return any(name == p or name.startswith(p + ".") for p in packages)


def plugin_imports(es: Iterable[Edge], plugins: Sequence[str] = PLUGINS,
                   loaders: frozenset[str] = PLUGIN_LOADERS) -> list[Edge]:
    """Run-time imports from a core module into a plugin package, outside the plugin loading.

    Args:
        es: Edges.
        plugins: Plugin packages.
        loaders: Modules whose lazy plugin imports are allowed.

    Returns:
        The offending edges.
    """
    return [e for e in es
            if e.kind != "type" and _in(e.dst, plugins) and not _in(e.src, plugins)
            and not (e.kind == "lazy" and e.src in loaders)]


def main(argv: Sequence[str] | None = None) -> int:
    """Print the graph; the exit status is 1 on a cycle or a plugin import."""
    parser = argparse.ArgumentParser(prog="python -m duavnet.tools.imports",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--quiet", action="store_true", help="print only cycles and plugin imports")
    args = parser.parse_args(argv)
    mods = discover(package_dirs())
    es = edges(mods)
    found = cycles(mods, es)
    bad = plugin_imports(es)
    if not args.quiet:
        print(f"modules ({len(mods)}):")
        for name, path in mods.items():
            print(f"  {name}  {len(path.read_text(encoding='utf-8').splitlines())} lines")
        print(f"edges ({len(es)}):")
        for e in es:
            print(f"  {e.src} -> {e.dst}  [{e.kind}, line {e.line}]")
    print(f"cycles ({len(found)}):")
    for c in found:
        print("  " + ", ".join(c))
    print(f"core imports of plugins ({len(bad)}):")
    for e in bad:
        print(f"  {e.src} -> {e.dst}  [{e.kind}, line {e.line}]")
    return 1 if found or bad else 0


if __name__ == "__main__":
    sys.exit(main())
