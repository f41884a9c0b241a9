"""The incremental observers of issue 17 against their plain full recomputations, bit for bit.

ClusterTally (the ClusterObserver's summary updated where states changed) must
equal summarize() of all states after every change, over hypothesis sequences
of state changes and at every step of whole runs; MainClusterTally (the
MissionObserver's main cluster) must equal main_cluster() and members().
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


# ---------------------------------------------------------------------- main cluster
class _Proto:
    def __init__(self, role: str, cluster: int) -> None:
        self.role, self.cluster, self.state_version = role, cluster, 0


class _Node:
    def __init__(self, i: int, sim, mission) -> None:
        self.id, self._sim, self.mission = i, sim, mission
        self.protocol = _Proto("UAV", -1)

    @property
    def alive(self) -> bool:
        return bool(self._sim.kin.alive[self.id])


def _fake_sim(n: int, paper: list[bool]):
    import numpy as np

    from duavnet.protocols.mission import PaperMission

    sim = type("Sim", (), {})()
    sim.n = n
    sim.kin = type("Kin", (), {})()
    sim.kin.alive = np.ones(n + 1, dtype=bool)
    sim.nodes = [_Node(i, sim, object.__new__(PaperMission) if paper[i] else object())
                 for i in range(n)]
    return sim


_CHANGE = st.tuples(st.integers(0, 29), st.sampled_from(["UAV", "DUAV", "CH"]),
                    st.integers(-1, 12), st.sampled_from(["dead", "same", "same"]),
                    st.booleans())


@settings(max_examples=300, deadline=None)
@given(n=st.integers(1, 30), paper=st.lists(st.booleans(), min_size=30, max_size=30),
       steps=st.lists(st.lists(_CHANGE, max_size=5), min_size=1, max_size=15))
def test_main_cluster_tally_equals_main_cluster_and_members(n, paper, steps):
    """Changes of role, cluster id and deaths, with the version bumped (or, for a death,
    sometimes not: the live count tells it); after each step the tally's value equals
    main_cluster() and members() of all nodes."""
    from duavnet.protocols.mission_observer import MainClusterTally, main_cluster, members

    sim = _fake_sim(n, paper)
    tally = MainClusterTally(sim)
    for step in steps:
        for i, role, cluster, life, bump in step:
            node = sim.nodes[i % n]
            p = node.protocol
            dies = life == "dead" and node.alive
            sim.kin.alive[node.id] &= life != "dead"
            p.role, p.cluster = role, cluster
            if bump or not dies:
                p.state_version += 1
        main, size = main_cluster(sim.nodes)
        want = (main, size, [] if main is None else members(sim.nodes, main))
        got = tally.get()
        assert got[:2] == want[:2] and [id(m) for m in got[2]] == [id(m) for m in want[2]]


@pytest.mark.parametrize(("overrides", "seed"), RUNS)
def test_main_cluster_tally_equals_the_plain_walk_at_every_step(overrides, seed):
    from duavnet.config import load_config
    from duavnet.protocols.mission_observer import MainClusterTally, main_cluster, members
    from duavnet.simulation import Simulation

    sim = Simulation(load_config(overrides=overrides, seed=seed))
    seen = {"steps": 0}

    class Check(Observer):
        def __init__(self, sim):
            super().__init__(sim)
            self.tally = MainClusterTally(sim)

        def observe(self, now):
            main, size = main_cluster(self.sim.nodes)
            got = self.tally.get()
            assert got[:2] == (main, size)
            assert got[2] == ([] if main is None else members(self.sim.nodes, main))
            seen["steps"] += 1

    sim.observers.append(Check(sim))
    sim.run()
    assert seen["steps"] > 50


@pytest.mark.parametrize(("overrides", "seed"), RUNS)
def test_state_cache_told_the_live_count_equals_a_full_read_at_every_step(overrides, seed):
    """StateCache.read(n_alive) looks only at nodes whose state_version moved while the
    live count stays; at every step it must equal node_states() and report as replaced
    exactly the states that differ from the last step's."""
    import numpy as np

    from duavnet.config import load_config
    from duavnet.simulation import Simulation

    sim = Simulation(load_config(overrides=overrides, seed=seed))
    seen = {"steps": 0, "replaced": 0}

    class Check(Observer):
        def __init__(self, sim):
            super().__init__(sim)
            self.cache = StateCache(sim.nodes)
            self.last: list[NodeState] | None = None

        def observe(self, now):
            got = self.cache.read(int(np.count_nonzero(self.sim.kin.alive[: self.sim.n])))
            full = node_states(self.sim)
            assert got == full
            if self.last is not None:
                assert [s for s in self.cache.replaced if s != full[s.id]] == \
                    [s for s, t in zip(self.last, full, strict=True) if s != t]
                seen["replaced"] += len(self.cache.replaced)
            self.last = full
            seen["steps"] += 1

    sim.observers.append(Check(sim))
    sim.run()
    assert seen["steps"] > 50 and seen["replaced"] > 0


@pytest.mark.parametrize(("overrides", "seed"), RUNS[1:3])
def test_records_with_the_plain_observers_equal_the_incremental_ones(monkeypatch, overrides,
                                                                    seed):
    """The whole record with ClusterObserver(versioned=False) (summarize() of every state at
    every step) and the MissionObserver's main cluster walked at every step."""
    from conftest import run_record

    import duavnet.clusters as clusters
    from duavnet.protocols import mission_observer
    from duavnet.protocols.mission_observer import MainClusterTally

    fast = run_record(overrides, seed)[1]
    init = clusters.ClusterObserver.__init__
    monkeypatch.setattr(clusters.ClusterObserver, "__init__",
                        lambda self, sim, versioned=None: init(self, sim, versioned=False))
    tinit = MainClusterTally.__init__

    def unversioned(self, sim):
        tinit(self, sim)
        self.versioned = False

    monkeypatch.setattr(MainClusterTally, "__init__", unversioned)
    calls = {"summarize": 0, "walk": 0}
    summarize_, walk = clusters.summarize, mission_observer.main_cluster

    def counted_summarize(*args):
        calls["summarize"] += 1
        return summarize_(*args)

    def counted_walk(*args):
        calls["walk"] += 1
        return walk(*args)

    monkeypatch.setattr(clusters, "summarize", counted_summarize)
    monkeypatch.setattr(mission_observer, "main_cluster", counted_walk)
    slow = run_record(overrides, seed)[1]
    assert calls["summarize"] > 50 and calls["walk"] > 50  # the plain paths ran
    assert slow.keys() == fast.keys()
    assert [k for k in fast if not (fast[k] == slow[k] or (fast[k] != fast[k]
                                                          and slow[k] != slow[k]))] == []
