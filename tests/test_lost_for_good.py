"""Messages lost for good while their link is up: what the invariant monitor found under loss.

ARQ gives up on a message after ``(neighbor_timeout + 1)`` beacon intervals;
under heavy loss every copy can be lost while beacons still get through, so
no link break is ever declared. Two consequences were found (the monitor's
``detached``, and a wrong recorded length at quiescence in the heavy-loss
property test) and fixed: a parent re-sends BM_D to a dropped child that
still beacons as its child, and a CM, BM_A or BM_D on a live tree link starts
a new ARQ round when the last one gave up. Each test loses chosen messages
for good by swallowing them at the sender.
"""

from __future__ import annotations

from test_invariant_monitor import _ch, _chain, _monitored


def test_dropped_child_whose_bm_d_is_lost_for_good_is_told_again():
    """The defect the monitor's ``detached`` names: the parent re-sends BM_D to a dropped child.

    The parent drops its child (as on a false break) and the BM_D telling the
    child is lost for good; the child still hears its parent, whose beacons look
    as before. The parent, hearing the child still beacon as its child, tells it
    again; the child leaves within the monitor's limit and rejoins.
    """
    run, mon = _monitored()
    root = max(run.protocols()[_ch(run)].branches)
    chain = _chain(run, root)
    parent, leaf = chain[-2], chain[-1]
    pp = run.protocols()[parent]
    real_send = pp.arq.send
    lost = []

    def send(dst, kind, **data):
        if dst == leaf and kind == "BM_D" and not lost:
            lost.append(data)  # this one never arrives
            return
        real_send(dst, kind, **data)

    pp.arq.send = send
    t0 = run.now
    pp.drop_child(t0, "test")
    run.run_to_quiescence(t0 + 1.0, quiet=20.0, limit=t0 + 300.0)
    assert lost and lost[0]["depth"] == pp.w_b + 1
    reminders = [e for e in run.sim.events if e[1] == "remind" and e[0] > t0]
    assert reminders and reminders[0][2] == parent and reminders[0][3]["child"] == leaf
    assert reminders[0][0] <= t0 + mon.detach_limit
    assert [e for e in mon.log if e[2] == "detached"] == []
    leaves = [e for e in run.sim.events if e[1] == "bm_d" and e[2] == leaf and e[0] > t0]
    assert leaves and leaves[0][0] <= t0 + mon.detach_limit
    assert not run.invariants()


def test_cm_lost_for_good_is_sent_again_and_the_ch_learns_the_true_length():
    run, mon = _monitored(n=9, n_b=2)
    ch = _ch(run)
    root = min(run.protocols()[ch].branches)
    chain = _chain(run, root)
    leaf = chain[-1]
    real = run.sim.network.unicast
    swallowed = []

    def unicast(src, dst, kind, data):
        if src == chain[-2] and kind == "CM":
            if first_seq[0] is None:
                first_seq[0] = data["seq"]
            if data["seq"] == first_seq[0]:
                swallowed.append(run.now)  # every copy of the first ARQ round
                return
        real(src, dst, kind, data)

    first_seq = [None]
    run.sim.network.unicast = unicast
    t0 = run.now
    run.sim.kill(leaf)  # its parent notices, becomes the leaf and sends CM(its depth)
    run.run_to_quiescence(t0 + 1.0, quiet=20.0, limit=t0 + 300.0)
    assert len(swallowed) >= 2 and swallowed[-1] - swallowed[0] >= mon.quiet / 3
    assert run.protocols()[ch].branches[root] == len(chain) - 1
    assert [e for e in run.sim.events if e[1] == "arq_give_up" and e[2] == chain[-2]
            and e[3]["msg"] == "CM"]
    assert not run.invariants()  # the CH's lengths are the true ones again


def test_a_member_that_left_and_asks_again_resets_the_branch_length():
    """Its LEAVE was lost, its chain dissolved; it asks its old parent again as a UAV.

    The parent still lists it and answers as to a lost JOIN_ACK; the branch
    now ends at it, so the CH must record that (found by the monitor's quiet
    check at loss 0.3: a CH kept recording 2 for a root that came back alone).
    """
    from cluster_helpers import FakeNode, message, static_config

    from duavnet.protocols.balanced import Balanced

    cfg = static_config(8, n_branches=2)
    node = FakeNode(0, cfg)
    ch = Balanced(node)
    ch.role, ch.cluster, ch.w_k = "CH", 0, cfg.khopca_max
    for root in (5, 6):
        ch.set_branch(root, 3, t=1.0)
        ch.mark_accepted(root, 0.5)
    node.env.run(until=4.0)
    ch.on_message(message("JOIN_REQ", 5, 0, token=7, t=4.0))
    assert [m[0] for m in node.take("JOIN_ACK")] == [5]
    assert ch.branches == {5: 1, 6: 3} and ch.branch_times[5] == 4.0
    ch.on_message(message("CM", 5, 0, length=3, t=2.0, hops=3))  # an older CM, late
    assert ch.branches[5] == 1
    pnode = FakeNode(4, cfg)
    p = Balanced(pnode)
    p.role, p.parent, p.cluster, p.w_b, p.child = "DUAV", 2, 0, 2, 6
    p.on_message(message("JOIN_REQ", 6, 4, token=1, t=0.0))
    assert [(m[0], m[2]["length"]) for m in pnode.take("CM")] == [(2, 3)]
