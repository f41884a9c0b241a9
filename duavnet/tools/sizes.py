"""Long modules and long functions: ``python -m duavnet.tools.sizes``.

Reads every module of the installed packages (the roots of
:mod:`duavnet.tools.imports`) and, when run from a source checkout, the
``benchmarks/`` scripts and ``tests/`` modules beside them, with :mod:`ast`
(nothing is imported), and prints every module longer than :data:`MAX_MODULE_LINES` lines and every
function or method longer than :data:`MAX_FUNCTION_LINES` lines.

A module's length is its number of lines. A function's length runs from its
``def`` line to its last line, docstring and nested functions included (a
nested function is also measured on its own). Decorators are not counted.

Files still being split are listed in :data:`ALLOWED`, the one allow-list:
their long modules and functions are printed as ``allowed`` and do not fail
the check. Shrink it as they are split; an entry that no longer matches
anything too long is printed as ``stale``.

The exit status is 1 if anything outside :data:`ALLOWED` is too long, else 0.
"""

from __future__ import annotations

import argparse
import ast
import fnmatch
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from duavnet.tools.imports import discover, package_dirs

#: A module longer than this is too long (lines).
MAX_MODULE_LINES = 600
#: A function longer than this is too long (lines, ``def`` to its last line).
MAX_FUNCTION_LINES = 60

#: Files (paths relative to the repository, ``fnmatch`` patterns) whose long modules and
#: functions do not fail the check yet: they are being split elsewhere. The one allow-list;
#: remove an entry once its file is within the limits.
ALLOWED: tuple[str, ...] = ()  # empty: every module and benchmark script is within the limits


@dataclass(frozen=True)
class Oversize:
    """One module or function over its limit.

    Attributes:
        path: File, relative to the repository (POSIX separators).
        line: First line (1 for a module, the ``def`` line for a function).
        name: ``"<module>"``, or the function's qualified name (``Class.method``).
        lines: Its length (lines).
        limit: The limit it exceeds (lines).
    """

    path: str
    line: int
    name: str
    lines: int
    limit: int

    @property
    def is_module(self) -> bool:
        """Whether this is a whole module (not a function)."""
        return self.name == "<module>"


def function_lengths(source: str) -> list[tuple[str, int, int]]:
    """Every function and method of a module with its length.

    Args:
        source: The module's text.

    Returns:
        ``(qualified name, def line, lines)`` in source order; nested functions
        are named ``outer.<locals>.inner`` and counted inside ``outer`` too.
    """
    out: list[tuple[str, int, int]] = []

    def walk(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = prefix + child.name
                out.append((name, child.lineno, child.end_lineno - child.lineno + 1))
                walk(child, name + ".<locals>.")
            elif isinstance(child, ast.ClassDef):
                walk(child, prefix + child.name + ".")
            else:
                walk(child, prefix)

    walk(ast.parse(source), "")
    return sorted(out, key=lambda f: f[1])


def oversized(files: Mapping[str, Path], max_module: int = MAX_MODULE_LINES,
              max_function: int = MAX_FUNCTION_LINES) -> list[Oversize]:
    """The modules and functions over their limits.

    Args:
        files: Display path (relative to the repository) to source file.
        max_module: Module limit (lines).
        max_function: Function limit (lines).

    Returns:
        Everything too long, by path and line.
    """
    out: list[Oversize] = []
    for rel, path in sorted(files.items()):
        text = path.read_text(encoding="utf-8")
        n = len(text.splitlines())
        if n > max_module:
            out.append(Oversize(rel, 1, "<module>", n, max_module))
        out += [Oversize(rel, line, name, length, max_function)
                for name, line, length in function_lengths(text) if length > max_function]
    return out


def is_allowed(path: str, allowed: Iterable[str] = ALLOWED) -> bool:
    """Whether ``path`` (relative to the repository) matches an allow-list pattern."""
    return any(fnmatch.fnmatchcase(path, pat) for pat in allowed)


def stale_entries(found: Iterable[Oversize], allowed: Iterable[str] = ALLOWED) -> list[str]:
    """Allow-list patterns that match nothing too long any more (to be removed)."""
    paths = {o.path for o in found}
    return [pat for pat in allowed if not any(fnmatch.fnmatchcase(p, pat) for p in paths)]


def source_files(root: Path | None = None) -> dict[str, Path]:
    """The files the check reads: package modules, ``benchmarks/*.py``, ``tests/*.py``.

    The last two only where they are present (a source checkout).

    Args:
        root: The repository (default: the parent of the ``duavnet`` package).

    Returns:
        Path relative to ``root`` (POSIX) to file.
    """
    dirs = package_dirs()
    root = root or dirs["duavnet"].parent
    files = (list(discover(dirs).values()) + sorted((root / "benchmarks").glob("*.py"))
             + sorted((root / "tests").glob("*.py")))
    out = {}
    for f in files:
        try:
            rel = f.resolve().relative_to(root.resolve()).as_posix()
        except ValueError:  # installed elsewhere (site-packages): name it by its package
            rel = f.as_posix()
        out[rel] = f
    return out


def render(found: Sequence[Oversize], allowed: Sequence[str] = ALLOWED) -> list[str]:
    """The report lines: each finding, marked ``allowed`` or ``TOO LONG``, then stale entries."""
    lines = []
    for o in found:
        mark = "allowed " if is_allowed(o.path, allowed) else "TOO LONG"
        what = "module" if o.is_module else f"line {o.line}: {o.name}"
        lines.append(f"{mark}  {o.path} {what}: {o.lines} lines (limit {o.limit})")
    lines += [f"stale allow-list entry: {pat}" for pat in stale_entries(found, allowed)]
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    """Print the long modules and functions; the exit status is 1 outside the allow-list."""
    parser = argparse.ArgumentParser(prog="python -m duavnet.tools.sizes",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--max-module", type=int, default=MAX_MODULE_LINES, metavar="LINES")
    parser.add_argument("--max-function", type=int, default=MAX_FUNCTION_LINES,
                        metavar="LINES")
    args = parser.parse_args(argv)
    found = oversized(source_files(), args.max_module, args.max_function)
    for line in render(found):
        print(line)
    bad = [o for o in found if not is_allowed(o.path)]
    print(f"{len(found)} over the limits, {len(bad)} outside the allow-list")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
