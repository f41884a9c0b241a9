"""The size checker (python -m duavnet.tools.sizes): made-up sources, then the package itself."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from duavnet.tools.sizes import (
    ALLOWED,
    Oversize,
    function_lengths,
    is_allowed,
    oversized,
    render,
    source_files,
    stale_entries,
)

ROOT = Path(__file__).resolve().parents[1]


def _body(n: int) -> str:
    """Statements of ``n`` lines, indented for a function body."""
    return "".join(f"    x{i} = {i}\n" for i in range(n))


SOURCE = (
    "import os\n"                                           # 1
    "def short():\n" + _body(2)                             # 2-4
    + "class A:\n"                                          # 5
    "    def method(self):\n"                               # 6
    '        """Doc\n\n        more.\n        """\n'         # 7-10
    "        def inner():\n"                                # 11
    "            return 1\n"                                # 12
    "        return inner\n"                                # 13
    "@staticmethod\n"                                       # 14
    "async def deco():\n" + _body(3)                        # 15-18
)


def test_function_lengths_count_def_to_last_line_docstring_and_nesting_included():
    assert function_lengths(SOURCE) == [
        ("short", 2, 3),
        ("A.method", 6, 8),  # its docstring (4 lines) and the nested function count
        ("A.method.<locals>.inner", 11, 2),
        ("deco", 15, 4),  # from the def line: the decorator is not counted
    ]


def test_oversized_finds_long_modules_and_functions_beyond_the_limits_only(tmp_path):
    long_fn = "def big():\n" + _body(60)  # 61 lines
    edge_fn = "def edge():\n" + _body(59)  # exactly 60: within the limit
    (tmp_path / "a.py").write_text(long_fn + edge_fn)
    (tmp_path / "b.py").write_text("x = 1\n" * 601)
    (tmp_path / "c.py").write_text("x = 1\n" * 600)
    files = {f"pkg/{n}.py": tmp_path / f"{n}.py" for n in "abc"}
    assert oversized(files) == [Oversize("pkg/a.py", 1, "big", 61, 60),
                                Oversize("pkg/b.py", 1, "<module>", 601, 600)]
    assert oversized(files, max_module=601, max_function=61) == []


def test_allow_list_patterns_and_stale_entries():
    found = [Oversize("duavnet/network.py", 1, "<module>", 609, 600),
             Oversize("benchmarks/run.py", 9, "main", 68, 60),
             Oversize("duavnet/new.py", 3, "f", 70, 60)]
    allowed = ("duavnet/network.py", "benchmarks/*", "duavnet/config*.py")
    assert [is_allowed(o.path, allowed) for o in found] == [True, True, False]
    assert not is_allowed("duavnet/networks.py", allowed)
    assert stale_entries(found, allowed) == ["duavnet/config*.py"]
    assert render(found, allowed) == [
        "allowed   duavnet/network.py module: 609 lines (limit 600)",
        "allowed   benchmarks/run.py line 9: main: 68 lines (limit 60)",
        "TOO LONG  duavnet/new.py line 3: f: 70 lines (limit 60)",
        "stale allow-list entry: duavnet/config*.py",
    ]


def test_source_files_cover_the_packages_the_benchmarks_and_the_tests():
    files = source_files(ROOT)
    for rel in ("duavnet/replay.py", "duavnet/study/runner.py", "protocols/balanced.py",
                "channels/__init__.py", "duavnet/tools/sizes.py", "tests/conftest.py",
                "tests/test_sizes_tool.py"):
        assert rel in files, rel
    assert any(rel.startswith("benchmarks/") for rel in files)


def test_nothing_outside_the_allow_list_is_too_long():
    bad = [line for line in render(oversized(source_files(ROOT)), ALLOWED)
           if line.startswith("TOO LONG")]
    assert bad == []


def test_every_module_and_benchmark_script_is_within_the_limits():
    assert oversized(source_files(ROOT)) == []


def test_command_line_exit_status_and_summary():
    res = subprocess.run([sys.executable, "-m", "duavnet.tools.sizes"], capture_output=True,
                         text=True, cwd=ROOT, check=False)
    assert res.returncode == 0, res.stdout + res.stderr
    assert res.stdout.splitlines()[-1].endswith(" 0 outside the allow-list")
    res = subprocess.run([sys.executable, "-m", "duavnet.tools.sizes", "--max-function", "5"],
                         capture_output=True, text=True, cwd=ROOT, check=False)
    assert res.returncode == 1 and "TOO LONG" in res.stdout
