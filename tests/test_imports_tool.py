"""The import-graph checker (python -m duavnet.tools.imports): a made-up package, duavnet."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from duavnet.tools.imports import Edge, cycles, discover, edges, main, package_dirs, plugin_imports

ROOT = Path(__file__).resolve().parents[1]


def _tree(tmp_path: Path, files: dict[str, str]) -> dict[str, Path]:
    for rel, text in files.items():
        f = tmp_path / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(text)
    return {"pkg": tmp_path / "pkg", "pkg.plug": tmp_path / "plug"}


FILES = {
    "pkg/__init__.py": "from pkg.core import run\n",
    "pkg/core.py": ("from pkg.util import helper\n"
                    "def run():\n    from pkg.plug import REGISTRY\n    return REGISTRY\n"),
    "pkg/util.py": ("from typing import TYPE_CHECKING\nimport os\n"
                    "if TYPE_CHECKING:\n    from pkg.core import run\n"
                    "def helper():\n    from . import core\n    return core\n"),
    "pkg/sub/__init__.py": "from pkg.sub.leaf import VALUE\n",
    "pkg/sub/leaf.py": "from ..util import helper\nVALUE = 1\n",
    "pkg/user.py": "import pkg.sub.leaf\nfrom pkg import sub\n",
    "pkg/loader.py": "def load():\n    import pkg.plug.a\n",
    "plug/__init__.py": "REGISTRY = {}\n",
    "plug/a.py": "from pkg.plug import REGISTRY\nfrom pkg.util import helper\n",
}


def test_discover_names_every_module_of_each_root(tmp_path):
    mods = discover(_tree(tmp_path, FILES))
    assert sorted(mods) == ["pkg", "pkg.core", "pkg.loader", "pkg.plug", "pkg.plug.a", "pkg.sub",
                            "pkg.sub.leaf", "pkg.user", "pkg.util"]
    assert mods["pkg.sub"] == tmp_path / "pkg" / "sub" / "__init__.py"


def test_edges_kinds_relative_imports_and_packages_run_on_the_way(tmp_path):
    es = {(e.src, e.dst, e.kind) for e in edges(discover(_tree(tmp_path, FILES)))}
    assert ("pkg.core", "pkg.util", "top") in es
    assert ("pkg.core", "pkg.plug", "lazy") in es
    assert ("pkg.util", "pkg.core", "type") in es  # under TYPE_CHECKING
    assert ("pkg.util", "pkg.core", "lazy") in es  # `from . import core` is the module
    assert ("pkg.sub.leaf", "pkg.util", "top") in es  # `..util` from pkg.sub.leaf
    # importing pkg.sub.leaf runs pkg.sub's __init__ first: an edge to the package too
    assert ("pkg.user", "pkg.sub", "top") in es and ("pkg.user", "pkg.sub.leaf", "top") in es
    # inside the package, the package's own __init__ is not a dependency of its modules
    assert ("pkg.sub.leaf", "pkg", "top") not in es
    assert ("pkg.plug.a", "pkg.plug", "top") in es  # a plugin importing its registry
    assert not any(dst == "os" for _, dst, _ in es)  # only the packages' own modules


def test_cycles_count_lazy_edges_but_not_type_only_ones(tmp_path):
    mods = discover(_tree(tmp_path, FILES))
    found = cycles(mods, edges(mods))
    # pkg.core -> pkg.util at the top, pkg.util -> pkg.core lazily: one component;
    # pkg.plug.a -> pkg.util -> pkg.core -> pkg.plug only reaches pkg.plug, not pkg.plug.a
    assert found == [["pkg.core", "pkg.util"]]
    only_types = [Edge("a", "b", "top", 1), Edge("b", "a", "type", 3)]
    assert cycles(["a", "b"], only_types) == []
    ring = [Edge("a", "b", "top", 1), Edge("b", "c", "lazy", 1), Edge("c", "a", "top", 1),
            Edge("c", "d", "top", 2)]
    assert cycles("abcd", ring) == [["a", "b", "c"]]


def test_plugin_imports_allow_only_the_loaders_lazy_imports(tmp_path):
    mods = discover(_tree(tmp_path, FILES))
    es = edges(mods)
    bad = {(e.src, e.dst) for e in plugin_imports(es, plugins=("pkg.plug",),
                                                  loaders=frozenset({"pkg.loader"}))}
    assert bad == {("pkg.core", "pkg.plug")}  # pkg.loader's lazy import is the plugin loading
    bad = {(e.src, e.dst) for e in plugin_imports(es, plugins=("pkg.plug",),
                                                  loaders=frozenset())}
    assert bad == {("pkg.core", "pkg.plug"), ("pkg.loader", "pkg.plug"),
                   ("pkg.loader", "pkg.plug.a")}


def test_on_duavnet_every_source_file_is_a_module_and_known_edges_are_listed():
    mods = discover(package_dirs())
    files = {p.resolve() for d in ("duavnet", "protocols", "channels", "studies")
             for p in (ROOT / d).rglob("*.py") if "__pycache__" not in p.parts}
    assert {p.resolve() for p in mods.values()} == files
    es = {(e.src, e.dst, e.kind) for e in edges(mods)}
    assert ("duavnet.cli", "duavnet.study_args", "lazy") in es
    assert ("duavnet.study.runner", "duavnet.study.storage", "top") in es


def test_command_prints_the_graph_and_its_status_says_whether_it_is_clean(capsys):
    status = main([])
    out = capsys.readouterr().out
    mods = discover(package_dirs())
    es = edges(mods)
    expect_bad = bool(cycles(mods, es) or plugin_imports(es))
    assert status == (1 if expect_bad else 0)
    assert f"modules ({len(mods)}):" in out and f"edges ({len(es)}):" in out
    p = subprocess.run([sys.executable, "-m", "duavnet.tools.imports", "--quiet"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == status
    assert "cycles (" in p.stdout and "edges (" not in p.stdout
