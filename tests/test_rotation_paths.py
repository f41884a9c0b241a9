"""The ROTATION and unicast speed-ups of issue 17 against their plain reference paths, bit for bit.

- the members' targets from the CH's cap centre (``formation.cap_target``) against
  ``formation.member_target``; the CH's axis in floats against ``PaperMission.axis``;
- the event loop's FIFO lanes (the network's constant latency, the beacon interval) against
  one heap;
- the event loop's collection threshold (``RUN_GC_THRESHOLD``) against CPython's;
- ``counters.Tally`` against ``collections.Counter``;
- whole runs with every fast path switched back to its reference (the CH's
  frame in arrays as before, targets by ``member_target``, no lane) against the
  default runs: the same records and traces.
"""

from __future__ import annotations

import gc
import math
from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from run_helpers import differing_keys, traced_run
from vec_strategies import VEC, unit

import duavnet.collector as collector_mod
import duavnet.protocols.mission as mission_mod
from duavnet.counters import Tally
from duavnet.formation import (
    cap_centre,
    cap_target,
    formation_radius,
    member_target,
    reference_perpendicular,
    rodrigues_floats,
    transport,
)
from duavnet.protocols.mission import ESCORT, PaperMission
from duavnet.simulation import CountingEnvironment


@settings(max_examples=300, deadline=None)
@given(ch=VEC, k=VEC, v=VEC, r_f=st.floats(0.0, 1e4), alpha=st.floats(0.0, math.pi))
def test_cap_target_equals_member_target(ch, k, v, r_f, alpha):
    k, v = unit(k), unit(v)
    want = member_target(np.array(ch), np.array(k), np.array(v), r_f, alpha)
    got = cap_target(cap_centre(ch, k, r_f), k, v, float(r_f), alpha)
    assert got.tobytes() == want.tobytes()


@settings(max_examples=300, deadline=None)
@given(x=VEC, m=VEC, same=st.booleans(), kept=st.none() | VEC)
def test_axis_floats_equal_the_array_axis(x, m, same, kept):
    if same:
        m = x  # the degenerate case: the last axis is kept
    mission = PaperMission.__new__(PaperMission)
    mission._k = None if kept is None else unit(kept)
    want = PaperMission.axis(mission, np.array(x), np.array(m))
    got = PaperMission._axis_floats(mission, list(x), list(m))
    assert np.array(got).tobytes() == want.tobytes()


# --------------------------------------------------------------------------- event loop
STEP = st.tuples(st.sampled_from([0.0, 0.05, 0.05, 0.05, 0.5, 1.0, 0.10000000000000002]),
                 st.sampled_from(["later", "later", "soon", "timeout", "in_lane"]))


def _order(program, lane: bool) -> list:
    env = CountingEnvironment()
    if lane:
        env.use_lane(0.05)
        env.use_lane(0.5)  # a second delay is ignored: those go to the heap
        env.use_second_lane(1.0)
        env.use_second_lane(0.5)  # set once
    log = []

    def chain(i, steps):
        def fire(arg):
            log.append((env.now, i, len(steps), arg))
            if steps:
                spawn(i, steps)
        return fire

    def spawn(i, steps):
        (delay, kind), rest = steps[0], steps[1:]
        if kind == "later":
            env.call_later(delay, chain(i, rest), (i, len(rest)))
        elif kind == "in_lane":  # call_in_lane == call_later(lane delay, ...)
            if lane:
                env.call_in_lane(chain(i, rest), (i, len(rest)))
            else:
                env.call_later(0.05, chain(i, rest), (i, len(rest)))
        elif kind == "soon":
            env.call_soon(chain(i, rest))
        else:
            env.timeout(delay).callbacks.append(lambda _e: chain(i, rest)("t"))

    for i, steps in enumerate(program):
        spawn(i, steps)
    env.run(until=50.0)
    return [*log, env.now, env.events_processed]


@settings(max_examples=150, deadline=None)
@given(st.lists(st.lists(STEP, min_size=1, max_size=8), min_size=1, max_size=12))
def test_the_lane_keeps_the_order_of_one_heap(program):
    assert _order(program, lane=True) == _order(program, lane=False)


def test_step_and_peek_see_the_lane():
    env = CountingEnvironment()
    env.use_lane(0.05)
    got = []

    def put(x):
        got.append(x)

    env.use_second_lane(0.05)  # the first lane's delay: ignored
    env.use_second_lane(0.03)
    env.call_later(0.05, put, "lane")
    env.call_later(0.03, put, "lane2")
    env.call_later(0.02, put, "heap")
    assert env.peek() == 0.02 and len(env._lane2) == 1
    env.step()
    assert env.peek() == 0.03
    env.step()
    assert env.peek() == 0.05
    env.step()
    assert got == ["heap", "lane2", "lane"] and env.now == 0.05 and env.peek() == math.inf


def test_run_collects_less_often_and_restores_the_thresholds():
    saved = gc.get_threshold()
    env = CountingEnvironment()
    seen = []
    env.call_later(1.0, lambda _a: seen.append(gc.get_threshold()))
    env.run()
    assert seen == [(collector_mod.RUN_GC_THRESHOLD, *saved[1:])]
    assert gc.get_threshold() == saved

    def fail(_a):
        raise KeyError("x")

    env.call_later(1.0, fail)
    with pytest.raises(KeyError):
        env.run()
    assert gc.get_threshold() == saved
    higher = (collector_mod.RUN_GC_THRESHOLD * 2, *saved[1:])
    try:  # a higher threshold in place stays
        gc.set_threshold(*higher)
        env.call_later(1.0, lambda _a: seen.append(gc.get_threshold()))
        env.run()
        assert seen[-1] == higher and gc.get_threshold() == higher
    finally:
        gc.set_threshold(*saved)


def test_call_later_passes_no_argument_to_other_callables():
    env = CountingEnvironment()
    with pytest.raises(TypeError):
        env.call_later(1.0, [].append, "x")


# --------------------------------------------------------------------------- counters
@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["A", "B", ("C", "lost")]), st.integers(-3, 90))))
def test_tally_counts_as_a_counter(ops):
    t, c = Tally(), Counter()
    for key, n in ops:
        t[key] += n
        c[key] += n
    assert t == c and dict(t) == dict(c) and list(t) == list(c)
    assert t["missing"] == 0 and sum(t.values()) == sum(c.values())
    assert t.most_common() == c.most_common()


# --------------------------------------------------------------------------- whole runs
def _reference_send_rotation(self, now):
    """send_rotation as it was before the float frame (arrays, member_target at the members)."""
    node = self.node
    est = self.estimate()
    if est is None:
        return
    x = node.position.copy()
    m = est[0]
    k = self.axis(x, m)
    enclose = (self.phase == ESCORT and self.escort_dir is not None
               and self.mc.escort_formation == "enclose")
    if self.mc.escort_axis == "escort" and self.phase == ESCORT and self.escort_dir is not None:
        k = self.escort_dir.copy()
    if self._v is None or self._k is None:
        v = reference_perpendicular(k)
    else:
        v = transport(self._v, np.array(self._k), k)
    self._k, self._v = tuple(k.tolist()), v
    max_len = self.max_branch()
    r_f = formation_radius(self.eps_d, max_len)
    pole = x
    if enclose:
        r_f = self.mc.escort_radius
        pole = m - k * (self.mc.escort_push * self.eps_m)
    beta = self.mc.beta_escort if self.phase == ESCORT else self.mc.beta
    n_slots = max(self.n_branches, len(self.protocol.branches))
    k_f, pole_f = tuple(k.tolist()), tuple(pole.tolist())
    for root, slot in self._branch_slots().items():
        v_i = rodrigues_floats(v, k_f, 2.0 * math.pi * slot / n_slots)
        # no "centre": the members take member_target of the frame
        node.send(root, "ROTATION", frac=beta / max_len, k=k_f, v=v_i, r_f=r_f,
                  ch_pos=pole_f, phase=self.phase, time=now, ch=node.id)


CASES = [
    ([], 1, None),
    (["sim.max_time=400", "mission.escort_formation=cap", "mission.escort_axis=escort"], 2,
     None),
    (["sim.max_time=400"], 0, "literal"),
    (["sim.max_time=300", "channel.loss=bernoulli", "channel.loss_p=0.3"], 3, None),
    (["sim.max_time=300", "channel.latency_model=distance", "channel.jitter=uniform",
      "channel.jitter_scale=0.1"], 4, None),
    (["sim.max_time=400", 'faults=[{kind = "kill", at = 100.0, node = 3}, {kind = "cut_link", '
      'at = 50.0, until = 200.0, nodes = [1, 2]}]'], 1, None),
    (["swarm.n_duavs=150", "zone.size=[1000.0, 1000.0, 1000.0]", "sim.max_time=40"], 0, None),
]




@pytest.mark.parametrize(("overrides", "seed", "preset"), CASES)
def test_runs_on_the_reference_paths_equal_the_fast_paths(monkeypatch, tmp_path, overrides, seed,
                                                          preset):
    calls = Counter()
    real_lane, real_target = CountingEnvironment.use_lane, mission_mod.member_target

    def lane(self, delay):
        calls["lane"] += 1
        real_lane(self, delay)

    def target(*args):
        calls["member_target"] += 1
        return real_target(*args)

    monkeypatch.setattr(CountingEnvironment, "use_lane", lane)
    real_lane2 = CountingEnvironment.use_second_lane

    def lane2(self, delay):
        calls["lane2"] += 1
        real_lane2(self, delay)

    monkeypatch.setattr(CountingEnvironment, "use_second_lane", lane2)
    monkeypatch.setattr(mission_mod, "member_target", target)
    fast, fast_tables = traced_run(tmp_path, "fast", overrides, seed, preset, trace_every=5)
    assert fast["sent_ROTATION"] > 0 and calls["member_target"] == 0
    latency_constant = "channel.latency_model=distance" not in overrides
    assert (calls["lane"] > 0) == latency_constant and calls["lane2"] == 1
    # the reference paths: the CH's frame in arrays, member_target, every event in the heap,
    # CPython's collection thresholds
    monkeypatch.setattr(collector_mod, "RUN_GC_THRESHOLD", 0)
    monkeypatch.setattr(PaperMission, "send_rotation", _reference_send_rotation)
    monkeypatch.setattr(CountingEnvironment, "use_lane", lambda self, delay: None)
    monkeypatch.setattr(CountingEnvironment, "use_second_lane", lambda self, delay: None)
    slow, slow_tables = traced_run(tmp_path, "slow", overrides, seed, preset, trace_every=5)
    assert calls["member_target"] > 0
    assert slow.keys() == fast.keys()
    differ = differing_keys(fast, slow)
    assert differ == [], {k: (fast[k], slow[k]) for k in differ}
    assert fast_tables == slow_tables
