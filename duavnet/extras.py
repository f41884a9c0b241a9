"""Optional packages: which extra brings each, and a one-line error when one is missing.

matplotlib (reports, snapshots), tqdm (progress) and the numeric stack are base
dependencies; only Dask (``study --scheduler``, extra ``distributed``) and the
development tools (``dev``, ``bench``) are optional. A command that needs a
missing package stops with one line naming the package and the install command
(exit status 2), never a traceback.
"""

from __future__ import annotations

import importlib.util

from duavnet.errors import DuavnetError

#: Top-level module -> (what needs it, the install command that brings it).
EXTRAS: dict[str, tuple[str, str]] = {
    "dask": ("study --scheduler (a Dask cluster)", "pip install 'duavnet[distributed]'"),
    "distributed": ("study --scheduler (a Dask cluster)", "pip install 'duavnet[distributed]'"),
    "selenium": ("the browser tests and docs/images/make_images.py", "pip install 'duavnet[dev]'"),
    "wsnsimpy": ("the benchmarks", "pip install 'duavnet[bench]'"),
    "hypothesis": ("the test suite", "pip install 'duavnet[dev]'"),
}


class MissingPackageError(DuavnetError):
    """A package that a command needs is not installed."""


def missing_message(module: str, what: str = "") -> str:
    """The one-line message for a missing ``module`` (a dotted name is cut to its top level).

    Args:
        module: Module name, e.g. ``"dask.distributed"``.
        what: What needed it; defaults to the known use of the module.
    """
    top = module.split(".")[0]
    use, install = EXTRAS.get(top, ("", ""))
    if not install:  # a base dependency: the installation is incomplete
        install = f"a dependency of duavnet, so the installation is incomplete: pip install {top}"
    return f"{what or use or 'this command'} needs the Python package {top!r}, which is not " \
           f"installed ({install})"


def installed(module: str) -> bool:
    """Whether ``module`` (dotted names allowed) can be imported."""
    try:
        return importlib.util.find_spec(module) is not None
    except (ModuleNotFoundError, ValueError):  # a parent package is missing
        return False


def require(module: str, what: str = "") -> None:
    """Raise :class:`MissingPackageError` (one line) unless ``module`` can be imported.

    Args:
        module: Module name, e.g. ``"dask.distributed"``.
        what: What needs it, for the message (e.g. ``"--scheduler"``).
    """
    if not installed(module):
        raise MissingPackageError(missing_message(module, what))
