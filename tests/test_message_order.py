"""Control messages arriving in any order: the newest decision wins (SPEC 7, decision times).

Loss, ARQ re-sends and jitter reorder the CMs of one branch and the BM_As of
one leaf. Each carries the time ``t`` of the decision it reports; whatever the
arrival order, the CH must end with the length of the newest CM, and a leaf
with the ``accept`` of the newest BM_A. (Hypothesis draws the decisions and a
permutation of their arrival.)
"""

from __future__ import annotations

from cluster_helpers import FakeNode, message, static_config
from hypothesis import given, settings
from hypothesis import strategies as st

from duavnet.protocols.balanced import Balanced


def _proto(node_id: int, **state) -> tuple[FakeNode, Balanced]:
    node = FakeNode(node_id, static_config(8, n_branches=3))
    p = Balanced(node)
    for k, v in state.items():
        setattr(p, k, v)
    return node, p


@st.composite
def decisions(draw, value):
    """Distinct decision times with a value each, and an arrival order (a permutation)."""
    times = draw(st.lists(st.floats(1.0, 100.0), min_size=1, max_size=8, unique=True))
    values = [draw(value) for _ in times]
    order = draw(st.permutations(range(len(times))))
    return [(times[i], values[i]) for i in order]


@settings(max_examples=200, deadline=None)
@given(decisions(st.integers(1, 9)))
def test_ch_keeps_the_length_of_the_newest_cm_whatever_the_arrival_order(cms):
    node, ch = _proto(0, role="CH", cluster=0, w_k=16)
    for root in (5, 6):
        ch.set_branch(root, 1, t=0.5)
        ch.mark_accepted(root, 0.5)
    for t, length in cms:
        ch.on_message(message("CM", 5, 0, length=length, t=t, hops=2))
    newest = max(cms)[1]
    assert ch.branches[5] == newest and ch.branches[6] == 1


@settings(max_examples=200, deadline=None)
@given(decisions(st.integers(0, 6)))
def test_leaf_applies_the_newest_bm_a_whatever_the_arrival_order(bmas):
    node, leaf = _proto(4, role="DUAV", parent=2, cluster=0, w_b=3)
    leaf.mark_linked(0.0)
    for t, length in bmas:
        leaf.on_message(message("BM_A", 2, 4, length=length, t=t))
    assert leaf.accept == (leaf.w_b <= max(bmas)[1])
