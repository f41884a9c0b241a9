"""A patch against the code it patches, timed from one shared state on both cores (issue 17).

A late window of a large mission costs hundreds of milliseconds a tick, and on
a shared host the CPU of the same window moves by up to 1.6x from one run to the
next: a change worth 3 % cannot be seen by timing two runs one after the
other. This benchmark runs the mission untimed to ``--at`` once, then, for
each pair, forks two copies of that one state (the same objects at the same
addresses) and runs both at the same time, one on each core, so that they
share whatever the host does meanwhile: the plain copy as it is, the other
after running ``--patch``. Each copy runs ``--warm`` ticks untimed, then times
``--window`` ticks (CPU, ``process_time``). A row is one pair, with the ratio
patched / plain; the events of both copies must agree (a patch must not
change what the run does).

The patch is a Python file run in the patched copy with ``sim`` (the
:class:`~duavnet.simulation.Simulation`) among its globals; it replaces
functions or methods, for example by loading a module's edited source::

    .venv/bin/python -m benchmarks.fork_pair --n 10000 --at 3000 --patch my_patch.py

``--control FILE`` is run the same way in the plain copy, before its warm-up:
the part of a patch's side effects that is not the change under test. One
reason: the two copies share the parent's pages until they write to them,
and a patch that writes much memory at once (rebuilds tables, moves memory
into huge pages) has taken its copy-on-write faults before the window, while
the plain copy takes them inside it. A patch that moved 207 MB of a
10 000-dUAV state into huge pages read 0.81 of the plain copy's CPU in one
pair that way, and 0.93-1.04 (four pairs) against a control that wrote every
page of the same mappings once (benchmarks/RESULTS_17.md, session 19).

POSIX only (``os.fork``). The run-up to t = 3000 at 10 000 dUAVs takes about
14 minutes of CPU; each pair takes ``2 (warm + window)`` ticks of CPU.
"""

from __future__ import annotations

import argparse
import json
import os
import runpy
import statistics
import sys
import time
from pathlib import Path
from typing import Any

from benchmarks.late import build


def _timed(sim: Any, warm: float, window: float) -> dict[str, Any]:
    """Run ``warm`` ticks untimed, then ``window`` ticks timed; CPU per tick and events."""
    t0 = sim.env.now
    sim.env.run(until=t0 + warm)
    e0 = sim.env.events_processed
    c0 = time.process_time()
    sim.env.run(until=t0 + warm + window)
    return {"cpu_ms_per_tick": 1000.0 * (time.process_time() - c0) / window,
            "events": sim.env.events_processed - e0}


def _child(sim: Any, patch: str | None, warm: float, window: float, fd: int) -> None:
    """One copy: patch it (if ``patch``), time it, write one JSON line to ``fd``, exit."""
    try:
        if patch is not None:
            runpy.run_path(patch, init_globals={"sim": sim})
        out = _timed(sim, warm, window)
    except BaseException as exc:  # reported by the parent; a child never returns
        out = {"error": f"{type(exc).__name__}: {exc}"}
    os.write(fd, (json.dumps(out) + "\n").encode())
    os._exit(0)


def pair(sim: Any, patch: str, warm: float, window: float,
         control: str | None = None) -> tuple[dict, dict]:
    """Time a plain and a patched copy of ``sim``'s state at the same time: (plain, patched).

    ``control`` (a file, or None) is run in the plain copy as ``patch`` is in the other.
    """
    fds = {}
    pids = []
    for name, p in (("plain", control), ("patched", patch)):
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:
            os.close(r)
            _child(sim, p, warm, window, w)
        os.close(w)
        fds[name] = r
        pids.append(pid)
    got = {}
    for name, r in fds.items():
        with os.fdopen(r) as fh:
            got[name] = json.loads(fh.readline() or '{"error": "no result"}')
    for pid in pids:
        os.waitpid(pid, 0)
    return got["plain"], got["patched"]


def rows(results: list[tuple[dict, dict]]) -> list[dict[str, Any]]:
    """The table's rows: each pair's CPU per tick, its ratio, and whether the events agree."""
    out = []
    for k, (plain, patched) in enumerate(results, 1):
        if "error" in plain or "error" in patched:
            out.append({"pair": k, "error": plain.get("error") or patched.get("error")})
            continue
        out.append({"pair": k, "plain_ms": plain["cpu_ms_per_tick"],
                    "patched_ms": patched["cpu_ms_per_tick"],
                    "ratio": patched["cpu_ms_per_tick"] / plain["cpu_ms_per_tick"],
                    "same_events": plain["events"] == patched["events"]})
    return out


def _line(row: dict[str, Any]) -> str:
    """One row of the table."""
    if "error" in row:
        return f"{row['pair']:4d}  error: {row['error']}"
    return (f"{row['pair']:4d}  {row['plain_ms']:13.2f}  {row['patched_ms']:15.2f}  "
            f"{row['ratio']:5.3f}  {'same' if row['same_events'] else 'DIFFER'}")


HEADER = "pair  plain ms/tick  patched ms/tick  ratio  events"


def render(table: list[dict[str, Any]]) -> str:
    """The table as text, with the median ratio."""
    lines = [HEADER, *map(_line, table)]
    ratios = [row["ratio"] for row in table if "error" not in row]
    if ratios:
        lines.append(f"median ratio patched / plain: {statistics.median(ratios):.3f} "
                     f"({len(ratios)} pairs, {min(ratios):.3f}-{max(ratios):.3f})")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Build the state once, time ``--pairs`` pairs from it, print the table."""
    ap = argparse.ArgumentParser(prog="benchmarks.fork_pair", description=__doc__.split("\n")[0])
    ap.add_argument("--patch", required=True, help="a Python file run in the patched copy")
    ap.add_argument("--control", help="a Python file run in the plain copy (default: none)")
    ap.add_argument("--n", type=int, default=10000, help="dUAVs")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--at", type=float, default=3000.0, help="untimed run-up (tick)")
    ap.add_argument("--warm", type=float, default=10.0, help="untimed ticks in each copy")
    ap.add_argument("--window", type=float, default=20.0, help="timed ticks in each copy")
    ap.add_argument("--pairs", type=int, default=5)
    args = ap.parse_args(argv)
    if not hasattr(os, "fork"):
        print("benchmarks.fork_pair needs os.fork (POSIX)", file=sys.stderr)
        return 2
    for opt, path in (("--patch", args.patch), ("--control", args.control)):
        if path is not None and not Path(path).is_file():
            print(f"{opt} {path!r}: no such file", file=sys.stderr)
            return 2
    if args.pairs < 1 or not (args.warm >= 0 and args.window > 0 and args.at > 0):
        print("--pairs must be >= 1, --warm >= 0, --window > 0 and --at > 0", file=sys.stderr)
        return 2
    c0 = time.process_time()
    sim = build(args.n, args.seed, args.at)
    print(f"{args.n} dUAVs, seed {args.seed}: run-up to t = {args.at:g} took "
          f"{time.process_time() - c0:.0f} s CPU; each copy {args.warm:g} ticks untimed, "
          f"{args.window:g} timed", flush=True)
    results = []
    print(HEADER, flush=True)
    for _ in range(args.pairs):
        results.append(pair(sim, args.patch, args.warm, args.window, args.control))
        print(_line(rows(results)[-1]), flush=True)
    print(render(rows(results)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
