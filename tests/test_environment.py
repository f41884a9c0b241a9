"""CountingEnvironment processes events exactly as simpy.Environment does.

duavnet's environment inlines SimPy's event loop and adds ``call_later`` /
``call_soon`` callbacks (duavnet/simulation.py). These tests run random
programs of processes, timeouts, conditions, shared events and callbacks on
both environments and require the same order of actions, the same clock and
the same results; the plain environment emulates ``call_later(d, f)`` by
``env.timeout(d).callbacks.append(f)`` and ``call_soon`` by starting a process
(one URGENT event now).
"""

from __future__ import annotations

import numpy as np
import pytest
import simpy
from hypothesis import given, settings
from hypothesis import strategies as st

from duavnet.simulation import CountingEnvironment

DELAYS = st.sampled_from([0.0, 0.05, 0.5, 1.0, 1.0, 2.0, 3.5])


def _later(env: simpy.Environment, delay: float, fn) -> None:
    if isinstance(env, CountingEnvironment):
        env.call_later(delay, fn)
    else:
        env.timeout(delay).callbacks.append(fn)


def _soon(env: simpy.Environment, fn) -> None:
    if isinstance(env, CountingEnvironment):
        env.call_soon(fn)
    else:  # a process starts with one URGENT event now, as call_soon schedules
        def once():
            fn(None)
            yield from ()

        env.process(once())


def _execute(env: simpy.Environment, program, untils) -> tuple[list, list]:
    log: list = []
    shared = env.event()

    def proc(i, steps):
        for k, (delay, kind) in enumerate(steps):
            if kind == "timeout":
                got = yield env.timeout(delay, value=(i, k))
            elif kind == "any":
                got = yield env.timeout(delay) | env.timeout(delay + 0.5)
                got = len(got.todict())
            elif kind == "shared":
                if not shared.triggered:
                    shared.succeed(i)
                got = yield shared
            else:  # "later": a callback chain of two steps, then go on
                _later(env, delay, lambda ev, i=i, k=k: log.append((env.now, "cb", i, k)))
                _soon(env, lambda ev, i=i, k=k: log.append((env.now, "soon", i, k)))
                got = yield env.timeout(delay)
            log.append((env.now, "proc", i, k, got))
        return i

    procs = [env.process(proc(i, steps)) for i, steps in enumerate(program)]
    results = []
    for u in untils:
        if u > env.now:
            results.append(env.run(until=u))
            log.append((env.now, "until", u))
    results.append(env.run())
    results.append([p.value for p in procs])
    return log, results


STEP = st.tuples(DELAYS, st.sampled_from(["timeout", "timeout", "any", "shared", "later"]))


@settings(max_examples=60, deadline=None)
@given(program=st.lists(st.lists(STEP, min_size=0, max_size=6), min_size=1, max_size=6),
       untils=st.lists(st.sampled_from([0.5, 1.0, 2.5, 4.0, 7.0]), max_size=3))
def test_same_order_clock_and_results_as_simpy(program, untils):
    untils = sorted(untils)
    plain = simpy.Environment()
    counting = CountingEnvironment()
    assert _execute(counting, program, untils) == _execute(plain, program, untils)
    assert counting.now == plain.now


def test_counts_every_processed_event():
    env = CountingEnvironment()

    def p():
        for _ in range(5):
            yield env.timeout(1)

    env.process(p())
    env.call_later(2.5, lambda ev: None)
    env.run()
    # Initialize + 5 timeouts + process end event + 1 callback
    assert env.events_processed == 8
    assert env.now == 5


def test_failure_propagates_like_simpy():
    for env in (simpy.Environment(), CountingEnvironment()):
        def bad(env=env):
            yield env.timeout(1)
            raise KeyError("boom")

        env.process(bad())
        try:
            env.run()
        except KeyError as e:
            assert e.args == ("boom",)
        else:  # pragma: no cover - the failure must surface
            raise AssertionError("the process failure was swallowed")


def test_until_in_the_past_and_untriggered_event_raise():
    env = CountingEnvironment()
    env.run(until=2)
    for bad in (1, 2):
        try:
            env.run(until=bad)
        except ValueError:
            pass
        else:  # pragma: no cover
            raise AssertionError(f"until={bad} accepted at now={env.now}")
    never = env.event()
    try:
        env.run(until=never)
    except RuntimeError as e:
        assert "until" in str(e)
    else:  # pragma: no cover
        raise AssertionError("an untriggered until event with an empty queue must raise")


# --------------------------------------------------------------------------- whole runs
class _PlainEnvironment(simpy.Environment):
    """simpy.Environment with the one attribute the record reads (no call_later, no shared)."""

    def __init__(self) -> None:
        super().__init__()
        self.events_processed = 0


def _record(monkeypatch, overrides: list[str], seed: int, plain: bool) -> dict:
    import duavnet.simulation as simulation
    from duavnet.config import load_config

    if plain:
        monkeypatch.setattr(simulation, "CountingEnvironment", _PlainEnvironment)
    else:
        monkeypatch.undo()
    rec = simulation.run(load_config(overrides=overrides, seed=seed))
    monkeypatch.undo()
    for key in ("wall_time_s", "events"):
        rec.pop(key)
    return rec


@pytest.mark.parametrize(("overrides", "seed"), [
    ([], 1),
    (["sim.max_time=300", "channel.loss=bernoulli", "channel.loss_p=0.2"], 2),
    (["sim.max_time=300", "channel.latency_model=distance", "channel.jitter=uniform",
      "channel.jitter_scale=0.1"], 3),
    # sightings relayed by BEACONs: the nodes read their tables at every beacon
    (["sim.max_time=300", "monitor.source=sensed", "monitor.sense_range=220"], 3),
    # issue 17's variants: the KHOPCA baseline, bursty loss, faults (kills, a cut, jamming:
    # the blocked per-receiver path), and a swarm above the dense limit (k-d tree rows)
    (["sim.max_time=300", "protocol.name=khopca"], 4),
    (["sim.max_time=300", "channel.loss=gilbert_elliott"], 5),
    (["sim.max_time=400", "channel.loss=bernoulli", "channel.loss_p=0.1",
      'faults=[{kind = "kill", at = 150.0, node = 3}, {kind = "cut_link", at = 50.0, '
      'until = 200.0, nodes = [1, 2]}, {kind = "jam", at = 100.0, until = 300.0, '
      'center = [250.0, 150.0, 250.0], radius = 60.0}]'], 1),
    (["swarm.n_duavs=140", "zone.size=[950.0, 950.0, 950.0]", "sim.max_time=30"], 0),
])
def test_run_on_plain_simpy_equals_the_fast_paths(monkeypatch, overrides, seed):
    """A whole mission on a plain simpy.Environment, where every node loop is a
    generator process and every message a timeout with a callback (no shared
    ROTATION clock, no call_later), gives the very record of the default
    environment with its callback chains and batched events."""
    fast = _record(monkeypatch, overrides, seed, plain=False)
    slow = _record(monkeypatch, overrides, seed, plain=True)
    if "monitor.source=sensed" in overrides:  # BEACONs did carry sightings
        from duavnet.messages import MESSAGE_SIZES

        assert fast["bytes_BEACON"] > fast["sent_BEACON"] * MESSAGE_SIZES["BEACON"]
    assert slow.keys() == fast.keys()
    differ = [k for k in fast if not (slow[k] == fast[k] or (slow[k] != slow[k]
                                                            and fast[k] != fast[k]))]
    assert differ == [], {k: (fast[k], slow[k]) for k in differ}


def test_start_schedules_the_run_once_and_the_caller_drives_the_loop():
    """Simulation.start() is run()'s set-up alone: the same processes, scheduled once."""
    from duavnet.config import load_config
    from duavnet.simulation import Simulation

    cfg = load_config(overrides=["swarm.n_duavs=4", "sim.max_time=20"], seed=3)
    driven = Simulation(cfg)
    driven.start()
    with pytest.raises(RuntimeError, match="already started"):
        driven.start()
    assert driven.kin.t == 0.0 and driven.network.counters.sent["BEACON"] == 0  # nothing ran
    # run() stops after the events of max_time that precede its stop event, the last
    # mobility step among them; the driven loop runs a little past it
    driven.env.run(until=cfg.sim.max_time + 1e-6)
    whole = Simulation(cfg)
    rec = whole.run()
    assert rec["end_time"] == whole.kin.t == driven.kin.t == cfg.sim.max_time
    assert np.array_equal(driven.kin.pos, whole.kin.pos)  # the same steps, the same world
    assert driven.network.counters.sent["BEACON"] > 0
    with pytest.raises(RuntimeError, match="already started"):
        whole.run()
