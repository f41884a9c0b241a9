"""Run every duavnet benchmark and print one table (issue 9).

Usage::

    .venv/bin/python -m benchmarks.run            # everything
    .venv/bin/python -m benchmarks.run --quick    # fewer repeats and seeds, no full 1000-dUAV
                                                  # mission, no 3000/10 000-dUAV runs
    .venv/bin/python -m benchmarks.run --only startup --baseline /tmp/base/.venv/bin/duavnet
    .venv/bin/python -m benchmarks.run --only beacon
    python benchmarks/run.py --only beacon --markdown benchmarks/RESULTS.md

Every measurement runs in a fresh interpreter (``--worker``), so peak memory
(``ru_maxrss``) belongs to that measurement alone and no run warms the caches
of another. All figures of the table come from the same invocation.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if __package__ in (None, ""):  # run as a script: make ``benchmarks`` importable
    sys.path.insert(0, str(ROOT))

SECTIONS = ("beacon", "mission", "scaling", "large", "huge", "startup")
#: Sections --quick runs when --only does not name them: not the full 1000-dUAV
#: mission (an hour on a loaded host) nor the 3000 and 10 000-dUAV runs.
QUICK_SKIPS = {"large", "huge"}


# ============================================================== worker side
def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _worker_beacon(spec: dict) -> dict:
    from benchmarks import beacon

    w = beacon.make_workload(spec["n"], seed=spec["seed"], ticks=spec["ticks"])
    expected, degree = beacon.expected_deliveries(w)
    fn = beacon.IMPLEMENTATIONS[spec["impl"]]
    out: dict = {}
    kwargs = {}
    if spec["impl"] == "wsnsimpy":
        kwargs = {"setup": spec["setup"]}
        if spec.get("check_setup"):
            out["direct_setup_identical"] = beacon.check_direct_setup(w)
    rss0 = _rss_mb()
    setup_s, run_s, cpu_s, count = fn(w, **kwargs)
    return {**out, "expected": expected, "degree": degree, "side": w.side,
            "setup_s": setup_s, "run_s": run_s, "cpu_s": cpu_s, "deliveries": count,
            "setup": kwargs.get("setup", ""), "rss_import_mb": rss0, "rss_peak_mb": _rss_mb()}


def _worker_mission(spec: dict) -> dict:
    from benchmarks import mission

    rss0 = _rss_mb()
    rec = mission.run_one(spec)
    rec["rss_import_mb"] = rss0
    rec["rss_peak_mb"] = _rss_mb()
    return rec


def worker(spec: dict) -> dict:
    """Run one measurement in this process and return its figures."""
    if spec["kind"] == "beacon":
        return _worker_beacon(spec)
    return _worker_mission(spec)


# ============================================================== parent side
def measure(spec: dict) -> dict:
    """Run ``worker(spec)`` in a fresh interpreter."""
    cmd = [sys.executable, "-m", "benchmarks.run", "--worker", json.dumps(spec)]
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"benchmark worker failed for {spec}:\n{p.stderr[-4000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def machine() -> dict:
    """The machine and software the table was measured on."""
    import numpy
    import scipy
    import simpy

    cpu = platform.processor() or "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        mem_gb = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    except (ValueError, OSError):
        mem_gb = float("nan")
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                                capture_output=True, text=True).stdout.strip()
    except OSError:
        commit = "?"
    return {
        "cpu": cpu, "cores": os.cpu_count(), "mem_gb": round(mem_gb, 1),
        "os": platform.platform(), "python": platform.python_version(),
        "numpy": numpy.__version__, "scipy": scipy.__version__, "simpy": simpy.__version__,
        "commit": commit, "date": time.strftime("%Y-%m-%d %H:%M"),
    }


class Table:
    """Rows of (benchmark, figure, value, target, verdict)."""

    def __init__(self) -> None:
        self.rows: list[tuple[str, str, str, str, str]] = []

    def add(self, bench: str, figure: str, value: str, target: str = "",
            ok: bool | None = None) -> None:
        verdict = "" if ok is None else ("PASS" if ok else "FAIL")
        self.rows.append((bench, figure, value, target, verdict))

    def text(self) -> str:
        head = ("benchmark", "figure", "value", "target", "")
        rows = [head, *self.rows]
        widths = [max(len(r[k]) for r in rows) for k in range(5)]
        out = []
        for n, r in enumerate(rows):
            out.append("  ".join(c.ljust(wd) if k < 2 else c.rjust(wd) if k == 2 else c.ljust(wd)
                                 for k, (c, wd) in enumerate(zip(r, widths, strict=True))).rstrip())
            if n == 0:
                out.append("  ".join("-" * wd for wd in widths))
        return "\n".join(out)

    def markdown(self) -> str:
        out = ["| benchmark | figure | value | target | |", "|---|---|--:|---|---|"]
        out += ["| " + " | ".join(r) + " |" for r in self.rows]
        return "\n".join(out)


def fmt_rate(x: float) -> str:
    return f"{x:,.0f}"


# -------------------------------------------------------------- beacon rows
def bench_beacon(t: Table, args: argparse.Namespace, raw: dict) -> None:
    """Beacon workload: the three implementations in rounds, one fresh process each.

    Rounds interleave the implementations so that a change of machine load hits
    them alike. wsnsimpy builds its network with ``add_node`` in the first round
    (timed and reported) and with the identical direct construction after.
    """
    ns = (200, 1000)
    impls = ("duavnet", "duavnet (callback)", "wsnsimpy", "simpy")
    rate: dict[tuple[str, int], float] = {}
    cpu_rate: dict[tuple[str, int], float] = {}
    for n in ns:
        res: dict[str, list[dict]] = {impl: [] for impl in impls}
        for rnd in range(args.repeat):
            for impl in impls:
                spec = {"kind": "beacon", "impl": impl, "n": n, "seed": args.seed, "ticks": 10,
                        "setup": "add_node" if rnd == 0 and not args.quick else "direct",
                        "check_setup": rnd == 0 and n <= 300}
                res[impl].append(measure(spec))
        raw[f"beacon/{n}"] = res
        expected = res["duavnet"][0]["expected"]
        degree = res["duavnet"][0]["degree"]
        for impl in impls:
            runs = res[impl]
            counts = {r["deliveries"] for r in runs}
            if counts != {expected}:
                raise RuntimeError(f"{impl} N={n}: counted {counts}, expected {expected}")
            # the fastest round decides (timeit's rule, as for the default mission): on a
            # shared host the noise only ever adds time; the median is shown beside it
            best = min(runs, key=lambda r: r["run_s"])
            run_s, cpu_s = best["run_s"], best["cpu_s"]
            med_s = statistics.median(r["run_s"] for r in runs)
            rate[(impl, n)] = expected / run_s
            cpu_rate[(impl, n)] = expected / cpu_s
            name = f"beacon N={n} {impl}"
            t.add(name, f"deliveries/s (wall, fastest of {len(runs)})", fmt_rate(expected / run_s))
            t.add(name, "deliveries/s (CPU of that round)", fmt_rate(expected / cpu_s))
            t.add(name, f"deliveries/s (wall, median of {len(runs)})", fmt_rate(expected / med_s))
            t.add(name, "event-loop wall time (fastest)", f"{run_s:.3f} s")
            if impl == "wsnsimpy":
                chk = [r["direct_setup_identical"] for r in runs if "direct_setup_identical" in r]
                if chk:
                    t.add(name, "direct setup == add_node lists", str(chk[0]), "True", chk[0])
                adds = [r["setup_s"] for r in runs if r["setup"] == "add_node"]
                if adds:
                    t.add(name, "setup wall time (add_node)", f"{adds[0]:.2f} s")
            else:
                t.add(name, "setup wall time (median)",
                      f"{statistics.median(r['setup_s'] for r in runs):.3f} s")
            t.add(name, "peak RSS of the measurement process",
                  f"{max(r['rss_peak_mb'] for r in runs):.0f} MB")
        t.add(f"beacon N={n}", "deliveries, every run of all four", f"{expected:,}",
              f"= 10 x sum(degree), mean degree {degree:.2f}", True)
    _beacon_ratio_rows(t, ns, rate, cpu_rate)


def _beacon_ratio_rows(t: Table, ns: tuple[int, ...], rate: dict[tuple[str, int], float],
                       cpu_rate: dict[tuple[str, int], float]) -> None:
    """duavnet's deliveries/s (wall and CPU) over wsnsimpy's and minimal SimPy's, per N."""
    for n in ns:
        for impl in ("duavnet", "duavnet (callback)"):
            gated = n == 1000 and impl == "duavnet"
            for clock, rt in (("wall", rate), ("CPU", cpu_rate)):
                r_w = rt[(impl, n)] / rt[("wsnsimpy", n)]
                r_s = rt[(impl, n)] / rt[("simpy", n)]
                t.add(f"beacon N={n} ratio", f"{impl} / wsnsimpy deliveries/s ({clock})",
                      f"{r_w:.2f}x", ">= 10x" if gated else "", (r_w >= 10.0) if gated else None)
                t.add(f"beacon N={n} ratio", f"{impl} / minimal SimPy deliveries/s ({clock})",
                      f"{r_s:.2f}x", ">= 1.5x" if gated else "", (r_s >= 1.5) if gated else None)


def bench_missions(t: Table, args: argparse.Namespace, raw: dict, which: set[str]) -> None:
    try:
        from benchmarks import mission
    except ImportError as e:  # pragma: no cover - until duavnet.simulation lands
        t.add("mission", "skipped", str(e))
        return
    mission.add_rows(t, args, raw, which, measure)


def bench_startup(t: Table, args: argparse.Namespace, raw: dict) -> None:
    """Total CPU time of ``duavnet run --set sim.max_time=1 --json``, beside a baseline's."""
    from benchmarks import startup

    exes = {"this": Path(sys.executable).with_name("duavnet")}
    if args.baseline:
        exes["baseline"] = Path(args.baseline)
    # bytecode cached, as an installed package runs (the first, untimed run of each writes it)
    res = startup.measure(exes, repeats=3 if args.quick else 7)
    raw["startup"] = res
    for name, r in res.items():
        t.add(f"start-up ({name})", "duavnet run --set sim.max_time=1: CPU (best)",
              f"{r['cpu_best_s']:.3f} s", f"wall {r['wall_of_best_s']:.3f} s, CPU median "
              f"{r['cpu_median_s']:.3f} s")
    if "baseline" in res:
        ratio = res["this"]["cpu_best_s"] / res["baseline"]["cpu_best_s"]
        t.add("start-up", "CPU time this / baseline (best of each)", f"{ratio:.2f}x", "<= 0.5x",
              ratio <= 0.5)


def floor_row(t: Table, raw: dict) -> None:
    """What the default mission's deliveries alone cost at the minimal SimPy rate.

    A simulator with one event per delivery and no protocol, channel or
    mobility code needs at least this long for the mission's deliveries; the
    row needs the beacon and mission sections of the same invocation.
    """
    beacon = raw.get("beacon/1000")
    runs = raw.get("mission/default")
    if not beacon or not runs:
        return
    simpy_runs = beacon["simpy"]
    rate = simpy_runs[0]["expected"] / min(r["run_s"] for r in simpy_runs)  # its fastest round
    deliveries = statistics.median(r["messages_delivered"] for r in runs)
    t.add("default mission vs minimal SimPy",
          "its deliveries at the minimal SimPy rate (N=1000)", f"{deliveries / rate:.3f} s",
          "one event per delivery, no model code: a floor for such a design")


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="benchmarks.run", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="1 repeat, fewer seeds, wsnsimpy without its O(N^3) add_node setup")
    ap.add_argument("--only", default="",
                    help=f"comma-separated subset of {','.join(SECTIONS)}")
    ap.add_argument("--repeat", type=int, default=None, help="repeats per beacon measurement")
    ap.add_argument("--seeds", type=int, default=None, help="seeds of the default mission")
    ap.add_argument("--mission-repeats", type=int, default=None,
                    help="runs of each default-mission seed, the fastest counts (default 3)")
    ap.add_argument("--seed", type=int, default=1, help="seed of the beacon workload")
    ap.add_argument("--ticks", type=int, default=300,
                    help="simulated ticks of the scaling missions (sim.max_time)")
    ap.add_argument("--large-n", type=int, default=1000,
                    help="dUAVs of the full mission of section large (10000: the issue-17 target "
                         "of 30 minutes, about 1-2 h today)")
    ap.add_argument("--baseline", default="",
                    help="duavnet executable of another installation (e.g. a git worktree of an "
                         "older commit with its own venv): start-up timed side by side with it")
    ap.add_argument("--json", default="", help="also write the raw figures to this file")
    ap.add_argument("--markdown", default="", help="also write the table as Markdown here")
    ap.add_argument("--worker", default="", help=argparse.SUPPRESS)
    return ap


def _sections(ap: argparse.ArgumentParser, args: argparse.Namespace) -> set[str]:
    """The sections to run; fills in the repeats and seeds ``--quick`` decides."""
    which = set(filter(None, args.only.split(","))) or (
        set(SECTIONS) - QUICK_SKIPS if args.quick else set(SECTIONS))
    unknown = which - set(SECTIONS)
    if unknown:
        ap.error(f"unknown section(s) {sorted(unknown)}; choose from {list(SECTIONS)}")
    if args.repeat is None:
        args.repeat = 1 if args.quick else 5
    if args.seeds is None:
        args.seeds = 3 if args.quick else 7
    if args.mission_repeats is None:
        args.mission_repeats = 1 if args.quick else 3
    if args.mission_repeats < 1:
        ap.error(f"--mission-repeats: got {args.mission_repeats}, expected an integer >= 1")
    return which


def main(argv: list[str] | None = None) -> int:
    ap = _parser()
    args = ap.parse_args(argv)
    if args.worker:
        print(json.dumps(worker(json.loads(args.worker))))
        return 0
    which = _sections(ap, args)
    m = machine()
    t = Table()
    raw: dict = {"machine": m}
    t0 = time.perf_counter()
    if "beacon" in which:
        bench_beacon(t, args, raw)
    if which & {"mission", "scaling", "large", "huge"}:
        bench_missions(t, args, raw, which)
    if "startup" in which:
        bench_startup(t, args, raw)
    floor_row(t, raw)
    elapsed = time.perf_counter() - t0
    _write(t, args, raw, elapsed, argv)
    return 0 if all(r[4] != "FAIL" for r in t.rows) else 1


def _write(t: Table, args: argparse.Namespace, raw: dict, elapsed: float,
           argv: list[str] | None) -> None:
    """Print the table under its header; also to ``--json`` (``raw``) and ``--markdown``."""
    m = raw["machine"]
    header = (f"duavnet benchmarks, commit {m['commit']}, {m['date']}\n"
              f"machine: {m['cpu']}, {m['cores']} cores, {m['mem_gb']} GB, {m['os']}\n"
              f"python {m['python']}, numpy {m['numpy']}, scipy {m['scipy']}, "
              f"simpy {m['simpy']}; whole run {elapsed:.0f} s")
    print(header)
    print()
    print(t.text())
    if args.json:
        Path(args.json).write_text(json.dumps(raw, indent=1))
    if args.markdown:
        Path(args.markdown).write_text(
            "# duavnet benchmark results\n\n"
            "Measured with `.venv/bin/python -m benchmarks.run "
            + " ".join(a for a in (argv if argv is not None else sys.argv[1:])) + "`.\n\n"
            + "```\n" + header + "\n```\n\n" + t.markdown() + "\n")


if __name__ == "__main__":
    sys.exit(main())
