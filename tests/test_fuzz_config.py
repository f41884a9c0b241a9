"""Hostile values for every public configuration key: exit 2, one line, no traceback, quickly.

Issue 20: 2108 hostile ``--set`` values over 68 keys found hangs (a period of 1e-320),
MemoryError (``swarm.n_branches=1e308``), NaN positions (``zone.size=1e308``) and
tracebacks (a 400-digit integer, ~3000-deep nesting). Every value drawn here is one no key
can run, so the command must refuse it the user-error way.
"""

from __future__ import annotations

import contextlib
import io
import math
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from duavnet.cli import main
from duavnet.config import all_keys

#: Fault fields, set through a one-fault ``faults`` array (``FAULT_KEYS[k]`` is its template).
FAULT_KEYS = {
    "faults.at": '[{{kind = "kill", at = {v}, node = 1}}]',
    "faults.until": '[{{kind = "cut_link", at = 1, until = {v}, nodes = [0, 1]}}]',
    "faults.node": '[{{kind = "kill", at = 5, node = {v}}}]',
    "faults.radius": '[{{kind = "jam", at = 5, center = [9, 9, 9], radius = {v}}}]',
    "faults.center": '[{{kind = "jam", at = 5, center = [{v}, 9, 9], radius = 50}}]',
}
KEYS = all_keys() + list(FAULT_KEYS)

#: Every name a string key accepts (registries and choice lists, written out here).
VALID_NAMES = {
    "balanced", "khopca", "paper", "drifter", "evader", "goal_seeker", "unit_disk",
    "log_distance", "fixed", "distance", "none", "uniform", "exponential", "normal",
    "bernoulli", "gilbert_elliott", "side", "ring", "file", "muav", "escort", "hover",
    "guard", "global", "sensed",
}

HUGE = 2**63


def toml_string(s: str) -> str:
    return '"' + "".join(c if c.isalnum() or c in " ._-/:" else f"\\u{ord(c):04x}"
                         for c in s if ord(c) < 0x10000 and not 0xD800 <= ord(c) < 0xE000) + '"'


def nested(depth: int) -> str:
    return "[" * depth + "1" + "]" * depth


#: (category, TOML text) of a hostile value.
hostile = st.one_of(
    st.tuples(st.just("huge int"), st.one_of(
        st.integers(HUGE, 10**400), st.integers(-(10**400), -HUGE)).map(str)),
    st.tuples(st.just("non-finite"), st.sampled_from(["inf", "-inf", "nan", "+nan"])),
    st.tuples(st.just("tiny float"), st.floats(5e-324, 1e-10).map(repr)),
    st.tuples(st.just("huge float"), st.floats(1e19, 1.7e308).map(repr)),
    st.tuples(st.just("deep nesting"), st.integers(4, 3000).map(nested)),
    st.tuples(st.just("string"), st.text(max_size=40).filter(
        lambda s: s not in VALID_NAMES).map(toml_string)),
    st.tuples(st.just("hostile string"), st.sampled_from(
        ['"/dev/zero"', '"../../etc/passwd"', '"<script>alert(1)</script>"', '""',
         '"' + "x" * 5000 + '"', '"' + "9" * 5000 + '"', '"inf"', '"\\u0000"'])),
)


def argv_for(key: str, text: str) -> list[str]:
    """``duavnet run`` with the value under test last (a short run, were it to start)."""
    base = ["run", "--set", "sim.max_time=5"]
    if key in FAULT_KEYS:
        return [*base, "--set", "faults=" + FAULT_KEYS[key].format(v=text)]
    if key == "swarm.deployment_file":  # a path is read only with the file deployment
        base += ["--set", "swarm.deployment=file"]
    return [*base, "--set", f"{key}={text}"]


#: Seconds one refusal may take: generous, as the machine may be loaded. A hang (a period
#: of 1e-320) or a 2 GiB allocation took minutes or forever.
BOUND_S = 30.0


#: Keys whose value is a position: a tiny positive coordinate is a position like any other.
POINT_KEYS = ("muav.goal", "muav.start", "mission.guard_point", "faults.center")


def accepted(key: str, text: str) -> bool:
    """The hostile values a key does accept: a fault's ``until = inf`` (open-ended), and a
    tiny positive coordinate (a position just inside the zone's border)."""
    if key == "faults.until" and text == "inf":
        return True
    try:
        return key in POINT_KEYS and 0 < float(text) <= 1e-9
    except ValueError:
        return False


def assert_refused(key: str, text: str) -> None:
    if accepted(key, text):
        return
    out, err = io.StringIO(), io.StringIO()
    t0 = time.monotonic()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv_for(key, text))
    took = time.monotonic() - t0
    shown = text if len(text) < 80 else text[:60] + "..."
    lines = err.getvalue().splitlines()
    assert rc == 2, (key, shown, rc, err.getvalue()[-500:], out.getvalue()[-300:])
    assert len(lines) == 1 and lines[0].startswith("duavnet: error: "), (key, shown, lines)
    assert "Traceback" not in err.getvalue() and out.getvalue() == ""
    assert len(lines[0]) < 700, (key, shown, len(lines[0]))
    assert took < BOUND_S, (key, shown, took)


@pytest.mark.parametrize("key", KEYS)
@settings(max_examples=12, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(value=hostile)
def test_every_key_refuses_hostile_values(key, value):
    assert_refused(key, value[1])


REPRESENTATIVES = ["9" * 400, str(-HUGE), "inf", "nan", "1e-320", "5e-324", "1e308",
                   nested(3000), nested(5), '"x"', '"/dev/zero"']


@pytest.mark.parametrize("key", KEYS)
def test_every_key_refuses_one_of_each_kind(key):
    """The same over one value of each kind, so no key misses a kind by chance."""
    for text in REPRESENTATIVES:
        assert_refused(key, text)


def test_keys_cover_every_public_key_and_bound():
    """Every public key is fuzzed, and every numeric key has a bound in one table."""
    from duavnet.config import BOUNDS, SECTIONS

    assert len(KEYS) >= 68 and set(all_keys()) <= set(KEYS)  # 67 keys and faults
    numeric = {f"{s}.{k}" for s, cls in SECTIONS.items() for k, v in vars(cls()).items()
               if isinstance(v, (int, float, tuple)) and not isinstance(v, bool)}
    # a list of points (muav.starts) is bounded by the zone check of every point
    from duavnet.config_keys import POINT_LIST_KEYS

    assert numeric - set(POINT_LIST_KEYS) == set(BOUNDS)
    assert all(0 <= lo < hi and math.isfinite(hi) for lo, hi in BOUNDS.values())
