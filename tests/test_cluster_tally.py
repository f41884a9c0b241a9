"""The incremental observers of issue 17 against their plain full recomputations, bit for bit.

ClusterTally (the ClusterObserver's summary updated where states changed) must
equal summarize() of all states after every change, over hypothesis sequences
of state changes and at every step of whole runs.
"""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from duavnet.cluster_tally import ClusterTally
from duavnet.clusters import NodeState, StateCache, Summary, node_states, summarize
from duavnet.observers import Observer


def _state(draw, n: int, i: int) -> NodeState:
    parent = draw(st.one_of(st.none(), st.integers(-1, n)))
    kids = tuple(draw(st.lists(st.integers(-1, n), max_size=4, unique=True)))
    role = draw(st.sampled_from(["UAV", "DUAV", "DUAV", "CH", "CH"]))
    if role == "CH" and draw(st.integers(0, 9)) > 0:  # as the protocols keep it, mostly
        parent = None
    return NodeState(i, draw(st.booleans()) or draw(st.booleans()), role, parent, kids,
                     {}, 0, 0, -1, False)


def _no_ch_loop(states: list[NodeState]) -> bool:
    """Whether no CH lies on a loop of links (structure() would never end there)."""
    from duavnet.clusters import Structure, _find_links

    st_ = Structure()
    _find_links(states, st_)
    for s in states:
        if s.role == "CH" and s.alive:
            x, seen = s.id, set()
            while x in st_.links and x not in seen:
                seen.add(x)
                x = st_.links[x]
                if x == s.id:
                    return False
    return True


@st.composite
def _programs(draw):
    """Initial states and a sequence of batches, each replacing some nodes' states."""
    n = draw(st.integers(1, 25))
    states = [_state(draw, n, i) for i in range(n)]
    batches = []
    for _ in range(draw(st.integers(1, 12))):
        ids = draw(st.lists(st.integers(0, n - 1), min_size=1, max_size=4, unique=True))
        batches.append([_state(draw, n, i) for i in ids])
    return states, batches


@settings(max_examples=400, deadline=None)
@given(program=_programs())
def test_tally_equals_summarize_after_every_batch_of_changes(program):
    states, batches = program
    if not _no_ch_loop(states):
        return
    tally = ClusterTally(states)
    assert Summary(*tally.fields()) == summarize(states)
    for batch in batches:
        after = list(states)
        for s in batch:
            after[s.id] = s
        if not _no_ch_loop(after):
            return
        replaced = [states[s.id] for s in batch]
        states[:] = after  # in place, as StateCache does
        tally.update(replaced)
        assert Summary(*tally.fields()) == summarize(states)


RUNS = [
    ([], 1),
    (["sim.max_time=400", "protocol.name=khopca"], 2),
    (["sim.max_time=400", "channel.loss=bernoulli", "channel.loss_p=0.3",
      'faults=[{kind = "kill", at = 50.0, node = 1}, {kind = "kill", at = 200.0, node = 4}]'], 4),
    (["swarm.n_duavs=150", "zone.size=[1008.0, 1008.0, 1008.0]", "sim.max_time=80"], 0),
]


@pytest.mark.parametrize(("overrides", "seed"), RUNS)
def test_tally_equals_summarize_at_every_step_of_a_run(overrides, seed):
    from duavnet.config import load_config
    from duavnet.simulation import Simulation

    sim = Simulation(load_config(overrides=overrides, seed=seed))
    seen = {"steps": 0, "updates": 0}

    class Check(Observer):
        def __init__(self, sim):
            super().__init__(sim)
            self.cache = StateCache(sim.nodes)
            self.tally = None

        def observe(self, now):
            states = self.cache.read()
            if self.tally is None:
                self.tally = ClusterTally(states)
            elif self.cache.replaced:
                self.tally.update(self.cache.replaced)
                seen["updates"] += 1
            assert Summary(*self.tally.fields()) == summarize(node_states(self.sim))
            seen["steps"] += 1

    sim.observers.append(Check(sim))
    sim.run()
    assert seen["steps"] > 50 and seen["updates"] > 5

