"""Mission benchmarks: the default mission, scaling with the swarm size, a 1000-dUAV run.

Every mission is one call of the public API, ``duavnet.simulation.run(cfg)``
with ``cfg = duavnet.config.build_config({}, overrides)``, timed around that
call (building the world included, imports and configuration excluded) in a
fresh interpreter per mission, so that ``ru_maxrss`` is that mission's peak.

Scaled missions keep the default density: the default zone is a 500 u cube for
20 dUAVs, so a swarm of N gets a cube of side ``500 (N / 20)^(1/3)``; the
``side`` deployment slab (a fixed fraction of the zone depth) then scales with
it, and so do the mean degree and the separation work per dUAV.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable

DEFAULT_N = 20
DEFAULT_SIDE = 500.0
SCALING_NS = (100, 300, 1000)
#: Short runs of very large swarms (dUAVs, ticks): their cost per tick.
HUGE = ((3000, 20), (10_000, 5))


def zone_side(n: int) -> float:
    """Cube side (u) that keeps the default dUAV density for ``n`` dUAVs."""
    return DEFAULT_SIDE * (n / DEFAULT_N) ** (1.0 / 3.0)


def scaled_overrides(n: int, seed: int, max_time: float | None) -> list[list]:
    """Overrides of a mission with ``n`` dUAVs at the default density."""
    ov: list[list] = [["swarm.n_duavs", n], ["zone.size", [zone_side(n)] * 3], ["sim.seed", seed]]
    if max_time is not None:
        ov.append(["sim.max_time", float(max_time)])
    return ov


def run_one(spec: dict) -> dict:
    """Run one mission (worker side) and return its figures."""
    from benchmarks.cost import event_cost
    from duavnet.config import build_config
    from duavnet.simulation import run

    cfg = build_config({}, [tuple(o) for o in spec["overrides"]])
    ec = event_cost()  # the unit of the issue-17 targets, in this process
    walls: list[float] = []
    cpus: list[float] = []
    rec: dict = {}
    for _ in range(int(spec.get("repeats", 1))):
        t0 = time.perf_counter()
        c0 = time.process_time()
        rec = run(cfg)
        cpus.append(time.process_time() - c0)
        walls.append(time.perf_counter() - t0)
    keep = ("success", "mission_time", "end_time", "events", "messages", "messages_delivered",
            "wall_time_s")
    # the fastest repeat (its CPU time too): the machine's noise only ever adds time (timeit's rule)
    best = walls.index(min(walls))
    ec = min(ec, event_cost())
    return {"wall_s": walls[best], "cpu_s": cpus[best], "wall_first_s": walls[0],
            "event_cost_s": ec, "ec_per_tick": cpus[best] / max(float(rec["end_time"]), 1.0) / ec,
            "wall_runs_s": walls, **{k: rec.get(k) for k in keep}}


def _median(runs: list[dict], key: str) -> float:
    return statistics.median(r[key] for r in runs)


def add_rows(t, args, raw: dict, which: set[str], measure: Callable[[dict], dict]) -> None:
    """Measure the mission sections in ``which`` and add their rows to table ``t``."""
    if "mission" in which:
        _default_rows(t, args, raw, measure)
    if "scaling" in which:
        _scaling_rows(t, args, raw, measure)
    if "huge" in which:
        _huge_rows(t, raw, measure)
    if "large" in which:
        _large_rows(t, raw, measure, getattr(args, "large_n", 1000))


def _default_rows(t, args, raw: dict, measure: Callable[[dict], dict]) -> None:
    """The default mission over ``args.seeds`` seeds: times, event costs, throughput, memory."""
    reps = args.mission_repeats
    runs = [measure({"kind": "mission", "overrides": [["sim.seed", s]], "repeats": reps})
            for s in range(args.seeds)]
    raw["mission/default"] = runs
    name = f"default mission ({DEFAULT_N} dUAVs)"
    wall = _median(runs, "wall_s")
    cpu = _median(runs, "cpu_s")
    best = f"fastest of {reps} runs" if reps > 1 else "one run"
    t.add(name, f"wall time (median of {len(runs)} seeds, {best} each)", f"{wall:.3f} s",
          "< 0.5 s", wall < 0.5)
    t.add(name, f"CPU time (median of {len(runs)} seeds, {best} each)", f"{cpu:.3f} s",
          "< 0.5 s", cpu < 0.5)
    ec = _median(runs, "ec_per_tick")
    t.add(name, f"event-costs per tick (median of {len(runs)} seeds)", f"{ec:,.0f}",
          "<= 450 (CPU per tick / CPU of one SimPy process event)", ec <= 450)
    t.add(name, "one SimPy process event (median)",
          f"{_median(runs, 'event_cost_s') * 1e6:.2f} us CPU", "the unit, same processes")
    t.add(name, "wall time min / max over seeds", f"{min(r['wall_s'] for r in runs):.3f} / "
          f"{max(r['wall_s'] for r in runs):.3f} s")
    if reps > 1:
        t.add(name, "wall time, first run of each seed (median)",
              f"{_median(runs, 'wall_first_s'):.3f} s", "lazy imports and cold caches in it")
    t.add(name, "simulated ticks (median)", f"{_median(runs, 'end_time'):.0f}",
          f"{sum(bool(r['success']) for r in runs)}/{len(runs)} succeeded; min "
          f"{min(r['end_time'] for r in runs):.0f}, max {max(r['end_time'] for r in runs):.0f}")
    t.add(name, "wall time per simulated tick (median)",
          f"{statistics.median(r['wall_s'] / r['end_time'] for r in runs) * 1e3:.3f} ms",
          "the mission's length varies with the seed; this does not")
    t.add(name, "events (median)", f"{_median(runs, 'events'):,.0f}")
    t.add(name, "events/s (median)",
          f"{statistics.median(r['events'] / r['wall_s'] for r in runs):,.0f}")
    t.add(name, "simulated ticks per wall second (median)",
          f"{statistics.median(r['end_time'] / r['wall_s'] for r in runs):,.0f}")
    t.add(name, "messages (median)", f"{_median(runs, 'messages'):,.0f}")
    t.add(name, "deliveries (median)", f"{_median(runs, 'messages_delivered'):,.0f}")
    t.add(name, "wall time per delivery (median)",
          f"{statistics.median(r['wall_s'] / max(r['messages_delivered'], 1) for r in runs) * 1e6:.2f}"  # noqa: E501
          " us", "everything included: protocols, mobility, observers")
    t.add(name, "peak RSS (max over seeds)", f"{max(r['rss_peak_mb'] for r in runs):.0f} MB",
          f"interpreter + imports {min(r['rss_import_mb'] for r in runs):.0f} MB")


def _scaling_rows(t, args, raw: dict, measure: Callable[[dict], dict]) -> None:
    """Missions of :data:`SCALING_NS` dUAVs for ``args.ticks`` ticks, then their ratios."""
    ticks = args.ticks
    n_seeds = 1 if args.quick else 3
    per_tick: dict[int, float] = {}
    per_tick_cpu: dict[int, float] = {}
    per_del: dict[int, float] = {}
    per_del_cpu: dict[int, float] = {}
    for n in SCALING_NS:
        runs = [measure({"kind": "mission", "overrides": scaled_overrides(n, s, ticks)})
                for s in range(n_seeds)]
        raw[f"mission/scaling/{n}"] = runs
        per_tick[n] = statistics.median(r["wall_s"] / r["end_time"] for r in runs)
        per_tick_cpu[n] = statistics.median(r["cpu_s"] / r["end_time"] for r in runs)
        name = f"mission {n} dUAVs, zone {zone_side(n):.0f} u, {ticks} ticks"
        full = all(r["end_time"] == ticks for r in runs)
        t.add(name, f"wall time per tick (median of {len(runs)})",
              f"{per_tick[n] * 1e3:.2f} ms", "" if full else "some runs ended early")
        t.add(name, "CPU time per tick (median)", f"{per_tick_cpu[n] * 1e3:.2f} ms")
        ec = statistics.median(r["ec_per_tick"] for r in runs)
        gated = n == 1000 and ticks == 100
        t.add(name, "event-costs per tick (median)", f"{ec:,.0f}",
              "<= 20 000" if gated else ("<= 20 000 at 100 ticks" if n == 1000 else ""),
              (ec <= 20_000) if gated else None)
        t.add(name, "events/s (median)",
              f"{statistics.median(r['events'] / r['wall_s'] for r in runs):,.0f}")
        t.add(name, "peak RSS (max)", f"{max(r['rss_peak_mb'] for r in runs):.0f} MB")
        per_del[n] = statistics.median(r["messages_delivered"] / (n * r["end_time"])
                                       for r in runs)
        per_del_cpu[n] = statistics.median(r["cpu_s"] / r["messages_delivered"]
                                           for r in runs)
        t.add(name, "deliveries per dUAV per tick (median)", f"{per_del[n]:.2f}",
              "the workload: grows with the mean degree")
        t.add(name, "CPU time per delivery (median)", f"{per_del_cpu[n] * 1e6:.2f} us")
    _scaling_ratio_rows(t, per_tick, per_tick_cpu, per_del, per_del_cpu)


def _scaling_ratio_rows(t, per_tick: dict[int, float], per_tick_cpu: dict[int, float],
                        per_del: dict[int, float], per_del_cpu: dict[int, float]) -> None:
    """Each scaling size against the smallest: per-tick time, workload, cost per delivery."""
    base = SCALING_NS[0]
    for n in SCALING_NS[1:]:
        ref = n * math.log(n) / (base * math.log(base))
        for clock, pt in (("wall", per_tick), ("CPU", per_tick_cpu)):
            ratio = pt[n] / pt[base]
            t.add(f"scaling {n} / {base} dUAVs", f"per-tick time ratio ({clock})",
                  f"{ratio:.2f}x", f"<= N log N ratio {ref:.2f}x (linear {n / base:.0f}x)",
                  ratio <= ref)
        t.add(f"scaling {n} / {base} dUAVs", "deliveries per dUAV-tick ratio",
              f"{per_del[n] / per_del[base]:.2f}x", "1x at a constant mean degree")
        t.add(f"scaling {n} / {base} dUAVs", "CPU time per delivery ratio",
              f"{per_del_cpu[n] / per_del_cpu[base]:.2f}x",
              f"log N ratio {math.log(n) / math.log(base):.2f}x")


def _huge_rows(t, raw: dict, measure: Callable[[dict], dict]) -> None:
    """The :data:`HUGE` missions (a few ticks each): event costs and memory."""
    for n, ticks_h in HUGE:
        r = measure({"kind": "mission", "overrides": scaled_overrides(n, 0, ticks_h)})
        raw[f"mission/huge/{n}"] = r
        name = f"mission {n} dUAVs, zone {zone_side(n):.0f} u, {ticks_h} ticks"
        t.add(name, "event-costs per tick", f"{r['ec_per_tick']:,.0f}",
              f"CPU {r['cpu_s'] / r['end_time']:.3f} s, wall {r['wall_s'] / r['end_time']:.3f}"
              " s per tick (world building included)")
        t.add(name, "peak RSS", f"{r['rss_peak_mb']:.0f} MB")


def _large_rows(t, raw: dict, measure: Callable[[dict], dict], n: int = 1000) -> None:
    """One full mission of ``n`` dUAVs at the default density (10 000: the 30-minute target)."""
    r = measure({"kind": "mission", "overrides": scaled_overrides(n, 0, None)})
    raw["mission/large"] = r
    name = f"full mission {n} dUAVs, zone {zone_side(n):.0f} u"
    t.add(name, "completed", "yes", f"success={r['success']}, {r['end_time']:.0f} ticks", True)
    target, ok = ("< 1800 s (issue 17)", r["wall_s"] < 1800.0) if n >= 10_000 else ("", None)
    t.add(name, "wall time", f"{r['wall_s']:.1f} s", target or f"CPU {r['cpu_s']:.1f} s", ok)
    if target:
        t.add(name, "CPU time", f"{r['cpu_s']:.1f} s")
    t.add(name, "wall time per tick", f"{r['wall_s'] / r['end_time'] * 1e3:.1f} ms",
          f"CPU {r['cpu_s'] / r['end_time'] * 1e3:.1f} ms")
    t.add(name, "event-costs per tick", f"{r['ec_per_tick']:,.0f}", "world building included")
    t.add(name, "events", f"{r['events']:,}", f"{r['events'] / r['wall_s']:,.0f} events/s")
    t.add(name, "peak RSS", f"{r['rss_peak_mb']:.0f} MB",
          f"interpreter + imports {r['rss_import_mb']:.0f} MB")
