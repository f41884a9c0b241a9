"""The ARQ receiver's duplicate filter: what it rejects, and that it forgets (bounded memory)."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from duavnet.messages import Message
from duavnet.protocols.khopca import Arq


class _Node:
    """The little of a node an ``Arq`` receiver uses: its clock and ``send`` (the ACKs)."""

    def __init__(self) -> None:
        self.now = 0.0
        self.alive = True
        self.acks: list[tuple[int, str, int]] = []

    def send(self, dst: int, kind: str, **data: object) -> None:
        self.acks.append((dst, kind, data["seq"]))


def _copy(src: int, seq: int) -> Message:
    return Message("CM", src, 0, {"seq": seq})


def test_a_copy_within_memory_is_a_duplicate_and_every_copy_is_acknowledged() -> None:
    node = _Node()
    arq = Arq(node, interval=0.5, budget=7.0)
    assert arq.accept(_copy(3, 1))
    node.now = arq.memory - 1e-6  # the last copy that can be a re-send of the first
    assert not arq.accept(_copy(3, 1))
    assert [a[2] for a in node.acks] == [1, 1]
    assert arq.accept(_copy(4, 1))  # the same seq from another sender is another message


def test_senders_heard_once_are_forgotten() -> None:
    node = _Node()
    arq = Arq(node, interval=0.5, budget=7.0)
    for k in range(1000):  # a node passing 1000 different neighbours, one message each
        node.now = float(k)
        assert arq.accept(_copy(k, 1))
    held = sum(map(len, arq._seen.values()))
    assert len(arq._seen) == held <= arq.memory + arq.budget + 1


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 4), st.integers(1, 6), st.floats(0.0, 3.0)),
                max_size=120))
def test_the_filter_is_a_memory_of_first_copies(arrivals: list[tuple[int, int, float]]) -> None:
    """Against a plain model: a copy is new unless its first copy was accepted < memory ago."""
    node = _Node()
    arq = Arq(node, interval=0.5, budget=2.0)
    first: dict[tuple[int, int], float] = {}
    for src, seq, gap in arrivals:
        node.now += gap
        t0 = first.get((src, seq))
        if t0 is not None and node.now - t0 < arq.memory:
            expect_new = False
        elif t0 is not None and node.now - t0 <= arq.memory + arq.budget:
            expect_new = None  # forgotten at the next sweep: either answer is the filter's
        else:
            expect_new = True
        got = arq.accept(_copy(src, seq))
        if expect_new is not None:
            assert got is expect_new
        if got:
            first[(src, seq)] = node.now
