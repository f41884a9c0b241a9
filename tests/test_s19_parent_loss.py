"""A dUAV that loses its parent dissolves its chain below it (SPEC 7, connection loss).

It becomes a UAV, sends BM_D down its chain (depth ``w_B + 1``: everything
below it) and a LEAVE to the lost parent. Without the BM_D the members below
would still leave, one by one, when their parent's beacon stops matching, so
whole missions and the invariant checks did not notice its absence (the
mutant ``parent_loss_no_bm_d`` of ``benchmarks.mutants`` survived them):
this test looks at the messages themselves.
"""

from __future__ import annotations

from cluster_helpers import FakeNode, beacon, static_config

from duavnet.protocols.balanced import Balanced


def _member(child: int | None) -> tuple[FakeNode, Balanced]:
    node = FakeNode(4, static_config(8))
    p = Balanced(node)
    p.role, p.parent, p.cluster, p.w_b, p.w_k = "DUAV", 2, 0, 2, 14
    p.child = child
    return node, p


def _below(child: int) -> dict:
    return {child: beacon(child, w_k=13, role="DUAV", cluster=0, w_b=3, heard_at=0.5)}


def test_a_member_whose_parent_left_n_sends_bm_d_down_its_chain_and_leave_up():
    node, p = _member(child=6)
    p.on_update(1.0, _below(6))  # the parent (2) is no longer in N
    assert p.role == "UAV" and p.parent is None and p.child is None
    assert [(dst, d["depth"]) for dst, _, d in node.take("BM_D")] == [(6, 3)]
    assert [dst for dst, _, _ in node.take("LEAVE")] == [2]
    assert [e for e, _ in node.events if e == "leave"] == ["leave"]


def test_a_leaf_whose_parent_left_n_sends_no_bm_d():
    node, p = _member(child=None)
    p.on_update(1.0, {})
    assert p.role == "UAV"
    assert node.take("BM_D") == []
    assert [dst for dst, _, _ in node.take("LEAVE")] == [2]
