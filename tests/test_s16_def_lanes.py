"""The lane writers: entries made by the network and the beacon loop equal the environment's own.

``Network.unicast`` and ``Node._beacon_tick`` append their lane entries
themselves (``CountingEnvironment.lane_writer`` / ``second_lane_writer``);
the reference is ``call_in_lane`` / ``call_in_second_lane``, which the tests
force by replacing the writers with ones that call them.
"""

from __future__ import annotations

from duavnet.config import build_config
from duavnet.simulation import CountingEnvironment, Simulation


def _run(seed: int, ticks: float, reference: bool) -> tuple[dict, int]:
    sim = Simulation(build_config({}, [("sim.seed", seed), ("sim.max_time", ticks)]))
    if reference:  # the writers call the environment's methods instead
        env = sim.env

        def lane(entry: tuple) -> None:
            env.call_in_lane(entry[3], entry[4])

        def lane2(entry: tuple) -> None:
            env.call_in_second_lane(entry[3], entry[4])

        class _Ids:  # the id is drawn by call_in_lane itself
            def __next__(self) -> int:
                return -1

        env.lane_writer = lambda: (lane, _Ids())  # type: ignore[method-assign]
        env.second_lane_writer = lambda: (lane2, _Ids())  # type: ignore[method-assign]
    rec = sim.run()
    rec.pop("wall_time_s", None)
    return rec, sim.env.events_processed


def test_writers_equal_the_environment_calls() -> None:
    """Whole short runs: the same record and event count with the writers and with the calls."""
    for seed in (1, 4):
        fast, n_fast = _run(seed, 120.0, False)
        ref, n_ref = _run(seed, 120.0, True)
        assert n_fast == n_ref
        assert fast == ref or repr(fast) == repr(ref)  # NaN fields compare by repr


def test_lane_entry_is_call_in_lane_entry() -> None:
    """The network's entry is the tuple call_in_lane appends (time, priority, next id, fn, arg)."""
    sim = Simulation(build_config({}, [("sim.seed", 1), ("sim.max_time", 30.0)]))
    sim.start()
    env = sim.env
    env.run(until=20.25)
    net = sim.network
    assert net._lane_delay == env.lane_delay  # the lane is in use
    src, dst = 0, 1
    net.unicast(src, dst, "ROTATION", {})
    mine = env._lane.pop()
    env.call_in_lane(mine[3], mine[4])
    ref = env._lane.pop()
    assert mine[:2] == ref[:2] and mine[3:] == ref[3:]
    assert ref[2] == mine[2] + 1  # consecutive ids from the same counter


def test_writers_share_the_id_counter() -> None:
    """Both writers draw their ids from the environment's one counter (the heap's too)."""
    env = CountingEnvironment()
    env.use_lane(0.01)
    env.use_second_lane(1.0)
    put, ids = env.lane_writer()
    put2, ids2 = env.second_lane_writer()
    assert ids is ids2 is env._eid
    a, b = next(ids), next(ids2)
    assert b == a + 1
    put((0.01, 1, a, print, None))
    put2((1.0, 1, b, print, None))
    assert env._lane[-1][2] == a and env._lane2[-1][2] == b

