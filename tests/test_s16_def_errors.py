"""formation_errors' floats (mission_observer._errors_floats) against distance3 per member."""

from __future__ import annotations

from types import SimpleNamespace

from hypothesis import given
from hypothesis import strategies as st

from duavnet.protocols.mission_observer import _errors_floats
from duavnet.vec3 import distance3

_f = st.floats(allow_nan=True, allow_infinity=True, width=64)
_v = st.tuples(_f, _f, _f)


@given(st.lists(st.tuples(_v, _v), min_size=1, max_size=12))
def test_errors_floats_are_distance3(pairs: list) -> None:
    """Bit for bit (repr: NaN and -0.0 included) the reference's list."""
    rows = [list(p) for p, _ in pairs]
    held = [SimpleNamespace(node=SimpleNamespace(id=i), _tgt=t) for i, (_, t) in enumerate(pairs)]
    got = _errors_floats(rows, held)  # type: ignore[arg-type]
    ref = [distance3(rows[mi.node.id], mi._tgt) for mi in held]
    assert repr(got) == repr(ref)


def test_errors_floats_follow_the_member_ids() -> None:
    """Each member's own row: swapped ids give swapped errors."""
    rows = [[0.0, 0.0, 0.0], [3.0, 4.0, 0.0]]
    held = [SimpleNamespace(node=SimpleNamespace(id=1), _tgt=(0.0, 0.0, 0.0)),
            SimpleNamespace(node=SimpleNamespace(id=0), _tgt=(0.0, 0.0, 1.0))]
    assert _errors_floats(rows, held) == [5.0, 1.0]  # type: ignore[arg-type]
