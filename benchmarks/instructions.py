"""Instructions executed inside ``sim.run()``, side by side with another version (issue 17).

On a shared host the CPU time of a run, and the cost of one SimPy event used
as its unit (:mod:`benchmarks.cost`), move with what the other programs do:
beside a memory-heavy process the event cost has measured 2.5-3.0 us instead
of 1.3 us, and in one run the two versions' event costs differed by 1.9x. An
instruction count does not depend on the load. Each version runs under
callgrind (valgrind), in its own interpreter, and only ``sim.run()`` is
counted: the process first builds and runs a 3-tick world (imports, the
lazily imported modules, numpy's first calls), then the measured one, whose
``run`` is called through ``eval`` so that callgrind's ``--toggle-collect``
can select exactly that call. ``PYTHONHASHSEED=0`` keeps set and dict orders
of strings the same between the runs::

    .venv/bin/python -m benchmarks.instructions --python ../base/.venv/bin/python
    .venv/bin/python -m benchmarks.instructions --python ../base/.venv/bin/python \\
        --seed 0 --ticks 20 --set swarm.n_duavs=1000 --set 'zone.size=[1842.0,1842.0,1842.0]'

A run under callgrind is about 50 times slower than without: the default
mission of seed 1 to its end (915 ticks) takes 1-2 minutes. The ``events``
column must be the same for both versions (the same simulation).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmarks.versions import interpreters, ratio_line

#: What the measured interpreter runs: a warm-up world, then the measured one.
_PROGRAM = """
import json, sys
from duavnet.config import build_config
from duavnet.simulation import Simulation
seed, ticks, extra = int(sys.argv[1]), float(sys.argv[2]), json.loads(sys.argv[3])
extra = [tuple(o) for o in extra]
Simulation(build_config({}, [("sim.seed", 1), ("sim.max_time", 3.0)] + extra)).run()
sim = Simulation(build_config({}, [("sim.seed", seed), ("sim.max_time", ticks)] + extra))
rec = eval("sim.run()")
print(json.dumps({"events": rec["events"], "end_time": rec["end_time"]}))
"""

_TOTAL = re.compile(r"^summary:\s+(\d+)", re.MULTILINE)


def count(python: str, seed: int, ticks: float, overrides: list[list]) -> dict:
    """Instructions of ``sim.run()`` of one mission under ``python``, with its events and end."""
    with tempfile.TemporaryDirectory() as tmp:
        prog = Path(tmp) / "measured.py"
        prog.write_text(_PROGRAM)
        out = Path(tmp) / "callgrind.out"
        env = dict(os.environ, PYTHONHASHSEED="0")
        cmd = ["valgrind", "--tool=callgrind", "--collect-atstart=no",
               "--toggle-collect=builtin_eval", f"--callgrind-out-file={out}",
               python, str(prog), str(seed), str(ticks), json.dumps(overrides)]
        done = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=tmp)
        if done.returncode != 0:
            raise RuntimeError(f"{python}: callgrind run failed:\n{done.stderr[-2000:]}")
        got = json.loads(done.stdout.strip().splitlines()[-1])
        m = _TOTAL.search(out.read_text())
        if m is None:
            raise RuntimeError(f"{python}: no instruction total in callgrind's output")
        got["instructions"] = int(m.group(1))
    return got


def main(argv: list[str] | None = None) -> int:
    """Count both versions and print one table."""
    ap = argparse.ArgumentParser(prog="benchmarks.instructions",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--python", help="the other version's interpreter (baseline)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--ticks", type=float, default=20000.0,
                    help="sim.max_time (default: the mission runs to its end)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a configuration override, the value as JSON (repeatable)")
    args = ap.parse_args(argv)
    if shutil.which("valgrind") is None:
        print("benchmarks.instructions needs valgrind (callgrind) on the PATH", file=sys.stderr)
        return 2
    overrides = []
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep:
            print(f"--set {item!r}: expected KEY=VALUE", file=sys.stderr)
            return 2
        overrides.append([key, json.loads(value)])
    pythons = interpreters(args.python)
    rows = {name: count(py, args.seed, args.ticks, overrides) for name, py in pythons.items()}
    print(f"seed {args.seed}, sim.max_time {args.ticks:g}, overrides {overrides or 'none'}")
    print(f"{'version':<9} {'instructions':>15} {'events':>9} {'end (tick)':>10}")
    for name, r in rows.items():
        print(f"{name:<9} {r['instructions']:>15,} {r['events']:>9} {r['end_time']:>10g}")
    ratio = ratio_line(rows, "instructions")
    if ratio:
        print(ratio)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
