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

``--start`` counts a window of a mission, for example the late phase of a
large swarm (mean degree about 35 at 300 dUAVs by t = 1800): valgrind runs
with instrumentation off (``--instr-atstart=no``, about 5x slower than a
plain run instead of 50x) to ``--start``, the process switches it on with
``callgrind_control -i on`` and only ``--start .. --ticks`` is counted; the
``events`` column is then the window's::

    .venv/bin/python -m benchmarks.instructions --python ../base/.venv/bin/python \\
        --seed 0 --start 1800 --ticks 1820 --set swarm.n_duavs=300 \\
        --set 'zone.size=[978.6,978.6,978.6]'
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
#: With a window (``start > 0``) the process runs under ``--instr-atstart=no``:
#: the mission runs uninstrumented to ``start``, asks callgrind_control to
#: switch instrumentation on for its own pid, and counts ``start .. ticks``.
_PROGRAM = """
import json, os, subprocess, sys
from duavnet.config import build_config
from duavnet.simulation import Simulation
seed, ticks, extra = int(sys.argv[1]), float(sys.argv[2]), json.loads(sys.argv[3])
start = float(sys.argv[4])
extra = [tuple(o) for o in extra]
cfg = build_config({}, [("sim.seed", seed), ("sim.max_time", ticks)] + extra)
if start > 0:
    sim = Simulation(cfg, keep_events=False)
    env = sim.env
    sim.start()
    stop = env.any_of([sim._done, env.timeout(ticks)])
    env.run(until=start)
    e0 = env.events_processed
    subprocess.run(["callgrind_control", "-i", "on", str(os.getpid())], check=True,
                   stdout=subprocess.DEVNULL)
    eval("env.run(until=stop)")
    print(json.dumps({"events": env.events_processed - e0, "end_time": env.now}))
else:
    Simulation(build_config({}, [("sim.seed", 1), ("sim.max_time", 3.0)] + extra)).run()
    sim = Simulation(cfg)
    rec = eval("sim.run()")
    print(json.dumps({"events": rec["events"], "end_time": rec["end_time"]}))
"""

_TOTAL = re.compile(r"^summary:\s+(\d+)", re.MULTILINE)


def count(python: str, seed: int, ticks: float, overrides: list[list],
          start: float = 0.0) -> dict:
    """Instructions of one mission under ``python``, with its events and end.

    Args:
        python: The interpreter (a version's venv).
        seed: ``sim.seed``.
        ticks: ``sim.max_time`` (ticks).
        overrides: ``[key, value]`` configuration overrides.
        start: Count only the window ``start .. ticks`` (ticks); 0 counts ``sim.run()``.
    """
    with tempfile.TemporaryDirectory() as tmp:
        prog = Path(tmp) / "measured.py"
        prog.write_text(_PROGRAM)
        out = Path(tmp) / "callgrind.out"
        env = dict(os.environ, PYTHONHASHSEED="0")
        window = ["--instr-atstart=no"] if start > 0 else []
        cmd = ["valgrind", "--tool=callgrind", *window, "--collect-atstart=no",
               "--toggle-collect=builtin_eval", f"--callgrind-out-file={out}",
               python, str(prog), str(seed), str(ticks), json.dumps(overrides), str(start)]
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
    ap.add_argument("--start", type=float, default=0.0,
                    help="count only the window --start .. --ticks (ticks); the run-up "
                         "runs uninstrumented (default 0: the whole sim.run())")
    args = ap.parse_args(argv)
    if not 0.0 <= args.start < args.ticks:
        print("--start must be in [0, --ticks)", file=sys.stderr)
        return 2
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
    rows = {name: count(py, args.seed, args.ticks, overrides, args.start)
            for name, py in pythons.items()}
    window = f", window from t = {args.start:g}" if args.start > 0 else ""
    print(f"seed {args.seed}, sim.max_time {args.ticks:g}{window}, "
          f"overrides {overrides or 'none'}")
    print(f"{'version':<9} {'instructions':>15} {'events':>9} {'end (tick)':>10}")
    for name, r in rows.items():
        print(f"{name:<9} {r['instructions']:>15,} {r['events']:>9} {r['end_time']:>10g}")
    ratio = ratio_line(rows, "instructions")
    if ratio:
        print(ratio)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
