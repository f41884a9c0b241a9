"""The declarative validation layer: one spec per configuration key, fault field and study key.

The specs are checked against what they describe (the sections' dataclasses and their
defaults), and the layer's one check path against the messages users see.
"""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from duavnet.config import SECTIONS, all_keys, build_config
from duavnet.config_spec import BOUNDS, SPECS
from duavnet.errors import ConfigError
from duavnet.faults import fault_tables
from duavnet.schema import (
    FLOAT,
    INT,
    POSITIVE,
    MissingError,
    Spec,
    Table,
    UnknownKeyError,
    at_least,
    describe,
)


def test_every_config_key_has_a_spec_with_unit_and_doc():
    assert list(SPECS) == all_keys()  # one spec per key, in the sections' field order
    for key, spec in SPECS.items():
        assert spec.unit and spec.doc, key
        assert "\n" not in spec.doc and len(spec.doc) <= 100, key
        assert describe(spec).startswith(spec.kind.expected)


@pytest.mark.parametrize("key", all_keys())
def test_spec_takes_its_default_and_names_where_its_choices_are(key):
    section, name = key.split(".")
    default = getattr(SECTIONS[section](), name)
    spec = SPECS[key]
    assert spec.kind.coerce(key, default) == default
    spec.check_value(key, default)  # the default meets its own rules and choices
    if isinstance(default, str) and spec.unit == "name":
        assert bool(spec.choices) != bool(spec.plugin), key  # a fixed list or a registry


#: The bounded keys whose 0 means "off" or "none" (their sections took 0 before the specs).
ZERO_MEANS_OFF = {
    "swarm.wobble_radius", "swarm.body_radius", "swarm.separation_c", "muav.wobble_radius",
    "muav.goal_weight", "channel.shadowing_db", "channel.latency", "channel.propagation_speed",
    "channel.jitter_scale", "channel.loss_p", "channel.ge_p_good_to_bad",
    "channel.ge_p_bad_to_good", "channel.ge_loss_good", "channel.ge_loss_bad",
    "protocol.khopca_max", "protocol.retransmit_interval", "mission.prediction_factor",
    "mission.w0", "mission.w1", "mission.escort_push", "mission.standoff", "monitor.noise",
    "monitor.delay", "sim.seed",
}


def test_zero_is_offered_exactly_where_it_means_off():
    """A bound message says "0 or a value in ..." exactly for these keys."""
    assert {k for k, (lo, _) in BOUNDS.items() if lo > 0 and SPECS[k].zero_allowed} \
        == ZERO_MEANS_OFF
    with pytest.raises(ConfigError, match=r"expected 0 or a value in \[1e-09, 1e\+07\]"):
        build_config({}, [("mission.standoff", 1e-12)])
    with pytest.raises(ConfigError, match=r"got 1e-12, expected a value in \[1e-09, 1e\+07\]"):
        build_config({}, [("swarm.eps_d", 1e-12)])


#: Scalar keys with a bound: a value beyond it must be refused naming the key.
SCALAR_BOUNDED = [k for k in BOUNDS
                  if not isinstance(getattr(SECTIONS[k.split(".")[0]](), k.split(".")[1]), tuple)]


@st.composite
def out_of_bound(draw: st.DrawFn) -> tuple[str, float | int]:
    key = draw(st.sampled_from(SCALAR_BOUNDED))
    lo, hi = BOUNDS[key]
    is_int = SPECS[key].kind is INT
    # below the bound: only sim.max_time's is shadowed (sim.dt = 1 is then too long)
    below = lo > 1 if is_int else lo > 0 and key != "sim.max_time"
    if below and draw(st.booleans()):
        v = draw(st.integers(1, lo - 1)) if is_int else draw(
            st.floats(lo / 1e6, lo, exclude_max=True))
    else:
        v = draw(st.integers(hi + 1, hi * 10 + 10)) if is_int else draw(
            st.floats(hi, hi * 100, exclude_min=True))
    return key, v


@settings(max_examples=150, deadline=None)
@given(case=out_of_bound())
def test_a_value_beyond_a_spec_bound_is_refused_naming_the_key(case):
    key, v = case
    with pytest.raises(ConfigError) as e:
        build_config({}, [(key, v)])
    assert e.value.key == key
    assert str(e.value).startswith(f"{key}: got ") and "expected" in str(e.value)


@pytest.mark.parametrize("key", SCALAR_BOUNDED)
def test_the_value_at_a_bound_is_accepted(key):
    lo, hi = BOUNDS[key]
    for v in (lo, hi):
        if key in ("sim.max_time", "sim.dt") and v == hi:
            continue  # a 1e7-tick run of the default swarm exceeds the wobble table
        if key == "sim.max_time" and v < 1:
            continue  # shorter than the default sim.dt
        cfg = build_config({}, [(key, v)])
        assert cfg.get(key) == v


# ---------------------------------------------------------------------------- tables
TABLE = Table({"n": Spec(INT, "a count", "count", (at_least(1),), required="a count n"),
               "x": Spec(FLOAT, "a length", "u", (POSITIVE,), default=2.0)})


def test_table_converts_applies_defaults_and_names_each_key():
    assert TABLE.validate("t", {"n": 3.0}) == {"n": 3, "x": 2.0}
    with pytest.raises(ConfigError, match=r"^t\.n: got 0, expected an integer >= 1$"):
        TABLE.validate("t", {"n": 0})
    with pytest.raises(ConfigError, match=r"^t\.x: got 'far', expected a number$"):
        TABLE.validate("t", {"n": 1, "x": "far"})
    with pytest.raises(ConfigError, match=r"^t\.n: got None, expected a count n$"):
        TABLE.validate("t", {})
    with pytest.raises(UnknownKeyError, match=r"^t\.nn: unknown key, got 2, expected one of "
                                              r"\['n', 'x'\] \(did you mean 'n'\?\)$"):
        TABLE.validate("t", {"n": 1, "nn": 2})


def test_study_style_table_says_missing_and_unknown_key():
    table = dataclasses.replace(TABLE, sep=" ", study_style=True)
    with pytest.raises(MissingError, match=r"^f\.toml \[t\] n: missing, expected a count n$"):
        table.validate("f.toml [t]", {})
    with pytest.raises(UnknownKeyError, match=r"^f\.toml \[t\] xx: unknown key, got 1, expected "
                                              r"one of \['n', 'x'\] \(did you mean 'x'\?\)$"):
        table.validate("f.toml [t]", {"n": 1, "xx": 1})


def test_fault_tables_are_the_fields_of_each_kind():
    tables = fault_tables(20)
    assert {k: set(t.fields) | set(t.extra) for k, t in tables.items()} == {
        "kill": {"kind", "at", "node"},
        "cut_link": {"kind", "at", "until", "nodes"},
        "jam": {"kind", "at", "until", "center", "radius", "crossing"},
    }
    assert math.isinf(tables["jam"].validate("f", {"at": 1, "center": [1, 2, 3],
                                                   "radius": 4})["until"])


# ---------------------------------------------------------------------------- study tables
def test_study_tables_have_a_spec_with_unit_and_doc_for_every_key():
    from duavnet.study import constants as c
    from duavnet.study import spec

    tables = [(spec.STUDY_TABLE, c.STUDY_KEYS), (spec.SWEEP_TABLE, c.SWEEP_KEYS),
              (spec.POINT_TABLE, c.POINT_KEYS), (spec.PAPER_TABLE, c.PAPER_KEYS),
              (spec.CHECK_TABLE, c.CHECK_KEYS), (spec.TOP_TABLE, ("study", "base", "sweeps"))]
    for table, keys in tables:
        assert tuple(table.fields) == keys
        assert all(s.unit and s.doc and "\n" not in s.doc for s in table.fields.values())


STUDY = {"study": {"name": "s", "runs": 1, "max_time": 10.0},
         "sweeps": [{"name": "n", "key": "swarm.n_duavs", "values": [3]}]}


@pytest.mark.parametrize("table, key, value, good, needle", [
    ("study", "include_base", "no", False,
     "s.toml [study] include_base: got 'no', expected true or false"),
    ("study", "note", 3, "3", "s.toml [study] note: got 3, expected a string"),
    ("sweep", "verdict", "no", False, "s.toml sweep 'n' verdict: got 'no', expected true or false"),
    ("sweep", "label", ["x"], "x", "s.toml sweep 'n' label: got ['x'], expected a string"),
    ("sweep", "key", 7, "swarm.n_branches", "s.toml sweep 'n' key: got 7, expected a string"),
    ("sweep", "set", 3, {"swarm.n_branches": 2},
     "s.toml sweep 'n' set: got 3, expected a table of key = value overrides"),
])
def test_study_text_and_switches_must_have_their_type(table, key, value, good, needle):
    """A switch was bool() of anything (verdict = "no" was true), a text str() of anything."""
    import copy

    from duavnet.errors import StudyError
    from duavnet.study import parse_study

    def with_value(v: object) -> dict:
        d = copy.deepcopy(STUDY)
        (d["study"] if table == "study" else d["sweeps"][0])[key] = v
        return d

    with pytest.raises(StudyError) as e:
        parse_study(with_value(value), "s.toml")
    assert str(e.value) == needle
    study = parse_study(with_value(good), "s.toml")  # a value of the right type is taken
    if key in ("note", "label", "verdict", "key"):
        holder = study if table == "study" else study.sweeps[0]
        assert getattr(holder, key) == good
