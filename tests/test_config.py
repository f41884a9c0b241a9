"""Configuration: defaults, TOML, overrides, validation errors, hashing."""

from __future__ import annotations

import math

import pytest

from duavnet.config import Config, all_keys, build_config, load_config, parse_value, to_toml
from duavnet.errors import ConfigError, UnknownNameError


def test_paper_defaults():
    cfg = Config()
    assert cfg.zone.size == (500.0, 500.0, 500.0)
    assert cfg.swarm.n_duavs == 20
    assert cfg.channel.range == 100.0
    assert cfg.swarm.wobble_radius == 50.0
    assert cfg.muav.wobble_radius == 150.0
    assert cfg.swarm.eps_d == 40.0
    assert cfg.muav.eps_m == 60.0
    assert cfg.swarm.n_branches == 3
    assert cfg.mission.beta == pytest.approx(math.pi / 2)
    assert cfg.swarm.speed == 0.8
    assert cfg.muav.speed < cfg.swarm.speed
    assert cfg.swarm.body_radius == 10.0
    assert cfg.sim.max_time == 20000.0
    assert cfg.khopca_max == 40


REQUIRED_KEYS = [
    "zone.size", "swarm.n_duavs", "swarm.n_branches", "swarm.eps_d", "swarm.wobble_radius",
    "swarm.speed", "muav.eps_m", "muav.wobble_radius", "muav.speed", "muav.behaviour",
    "channel.range", "channel.latency", "channel.loss", "channel.loss_p", "sim.dt",
    "sim.max_time", "sim.seed",
]


@pytest.mark.parametrize("key", REQUIRED_KEYS)
def test_public_keys_exist(key):
    assert key in all_keys()


def test_overrides_are_typed():
    cfg = load_config(overrides=["swarm.n_duavs=7", "channel.loss=bernoulli",
                                 "channel.loss_p=0.25", "zone.size=300",
                                 "protocol.rebalance=false"])
    assert cfg.swarm.n_duavs == 7
    assert cfg.channel.loss == "bernoulli"
    assert cfg.channel.loss_p == 0.25
    assert cfg.zone.size == (300.0, 300.0, 300.0)
    assert cfg.protocol.rebalance is False


def test_int_accepted_for_float():
    assert load_config(overrides=["swarm.eps_d=45"]).swarm.eps_d == 45.0


def test_toml_file_and_override_order(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("[swarm]\nn_duavs = 11\n[channel]\nrange = 120\n")
    cfg = load_config(f, ["swarm.n_duavs=12"], seed=9)
    assert (cfg.swarm.n_duavs, cfg.channel.range, cfg.sim.seed) == (12, 120.0, 9)


def test_config_show_round_trips(tmp_path):
    cfg = load_config(overrides=["swarm.n_duavs=9", "muav.behaviour=evader"])
    f = tmp_path / "rt.toml"
    f.write_text(to_toml(cfg))
    again = load_config(f)
    assert again == cfg
    assert again.config_hash() == cfg.config_hash()


def test_hash_ignores_seed_but_not_parameters():
    a = load_config(seed=1)
    b = load_config(seed=2)
    c = load_config(overrides=["swarm.n_duavs=21"], seed=1)
    assert a.config_hash() == b.config_hash()
    assert a.config_hash() != c.config_hash()
    assert len(a.config_hash()) == 16


def test_misspelt_key_suggests():
    with pytest.raises(UnknownNameError) as e:
        load_config(overrides=["swarm.n_branchs=3"])
    assert "swarm.n_branches" in str(e.value)
    assert "did you mean" in str(e.value)


def test_misspelt_section_suggests():
    with pytest.raises(ConfigError) as e:
        build_config({"swram": {"n_duavs": 3}})
    assert "swarm" in str(e.value)


@pytest.mark.parametrize("key", all_keys())
def test_a_key_written_outside_its_section_names_the_section(key):
    section, name = key.split(".")
    owners = [k for k in all_keys() if k.split(".")[1] == name]
    with pytest.raises(UnknownNameError) as e:
        build_config({name: 1})
    assert f"did you mean {owners[0]!r}? write it under [{owners[0].split('.')[0]}]" in str(e.value)


def test_a_study_definition_given_as_a_config_says_so(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('[study]\nname = "x"\n')
    with pytest.raises(UnknownNameError) as e:
        load_config(p)
    assert "duavnet study FILE" in str(e.value)


@pytest.mark.parametrize("key", ["faults[0].at", "faults.at"])
def test_a_fault_field_cannot_be_set_alone_and_the_error_shows_how(key):
    with pytest.raises(UnknownNameError) as e:
        load_config(overrides=[f"{key}=5"])
    msg = str(e.value)
    assert e.value.key == key and "faults are set as a whole" in msg
    # the syntax the hint shows is one that loads
    shown = msg.split("--set '", 1)[1].rsplit("'", 1)[0]
    cfg = load_config(overrides=[shown])
    assert cfg.faults and cfg.faults[0].kind == "kill"


def test_a_section_without_a_key_lists_the_keys_instead_of_guessing():
    with pytest.raises(UnknownNameError) as e:
        load_config(overrides=["swarm.=3"])
    msg = str(e.value)
    assert e.value.key == "swarm." and "did you mean" not in msg
    assert "'n_duavs'" in msg and "'speed'" in msg


def test_a_step_longer_than_the_run_is_an_error():
    with pytest.raises(ConfigError) as e:
        load_config(overrides=["sim.dt=5000", "sim.max_time=50"])
    assert e.value.key == "sim.dt" and "sim.max_time = 50.0" in str(e.value)
    assert load_config(overrides=["sim.dt=50", "sim.max_time=50"]).sim.dt == 50.0


def test_misspelt_plugin_suggests():
    with pytest.raises(UnknownNameError) as e:
        load_config(overrides=["muav.behaviour=evadr"])
    assert "evader" in str(e.value)
    with pytest.raises(UnknownNameError) as e:
        load_config(overrides=["channel.loss=bernouli"])
    assert "bernoulli" in str(e.value)


@pytest.mark.parametrize(
    ("item", "key", "expected"),
    [
        ("channel.range=-5", "channel.range", "> 0"),
        ("swarm.n_branches=0", "swarm.n_branches", ">= 1"),
        ("swarm.speed=0", "swarm.speed", "> 0"),
        ("muav.speed=-1", "muav.speed", "> 0"),
        ("channel.loss_p=1.5", "channel.loss_p", "[0, 1]"),
        ("zone.size=0", "zone.size", "> 0"),
        ("zone.size=[1, 2]", "zone.size", "three"),
        ("swarm.n_duavs=abc", "swarm.n_duavs", "integer"),
        ("swarm.n_duavs=2.5", "swarm.n_duavs", "integer"),
        ("swarm.eps_d=true", "swarm.eps_d", "number"),
        ("protocol.rebalance=3", "protocol.rebalance", "true or false"),
        ("sim.max_time=inf", "sim.max_time", "finite"),
    ],
)
def test_bad_values_name_key_value_and_expectation(item, key, expected):
    with pytest.raises(ConfigError) as e:
        load_config(overrides=[item])
    msg = str(e.value)
    assert msg.startswith(key)
    assert expected in msg
    assert item.split("=", 1)[1].strip("[]").split(",")[0].lower() in msg.lower()


def test_malformed_toml(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("[swarm\nn_duavs = 3\n")
    with pytest.raises(ConfigError) as e:
        load_config(f)
    assert "valid TOML" in str(e.value)


def test_missing_file():
    with pytest.raises(ConfigError) as e:
        load_config("/nonexistent/x.toml")
    assert "--config" in str(e.value)


def test_override_without_equals():
    with pytest.raises(ConfigError):
        load_config(overrides=["swarm.n_duavs"])


def test_parse_value():
    assert parse_value("3") == 3
    assert parse_value("0.5") == 0.5
    assert parse_value("true") is True
    assert parse_value("[1, 2, 3]") == [1, 2, 3]
    assert parse_value("evader") == "evader"


def test_config_is_frozen():
    cfg = Config()
    with pytest.raises(AttributeError):
        cfg.swarm.n_duavs = 3  # type: ignore[misc]


def test_every_configuration_key_is_documented_in_the_model():
    """docs/model.md records every modelling choice with its key: a new key needs its entry."""
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "model.md").read_text()
    import re

    # the whole key: channel.range is not documented by channel.range_model
    missing = [k for k in all_keys() if not re.search(rf"{re.escape(k)}(?!\w)", doc)]
    assert missing == []


def test_every_record_field_is_documented_in_the_model():
    """Every key of the run record is named in docs/model.md, literally or by its pattern."""
    import re
    from pathlib import Path

    from duavnet.messages import MESSAGE_SIZES
    from duavnet.network import DROP_CAUSES
    from duavnet.simulation import run

    doc = (Path(__file__).resolve().parents[1] / "docs" / "model.md").read_text()
    rec = run(load_config(overrides=["sim.max_time=5"]))
    kinds = "|".join(map(re.escape, MESSAGE_SIZES))
    causes = "|".join(DROP_CAUSES)
    patterns = {rf"(sent|delivered|bytes)_({kinds})": "`sent_<KIND>`",
                rf"dropped_({kinds})_({causes})": "`dropped_<KIND>_<cause>`",
                rf"dropped_({causes})": "`dropped_<cause>`"}
    missing = []
    for key in rec:
        if f"`{key}`" in doc:
            continue
        pat = next((p for p in patterns if re.fullmatch(p, key)), None)
        if pat is None or patterns[pat] not in doc:
            missing.append(key)
    assert missing == []


@pytest.mark.parametrize("overrides", [
    [], ["swarm.n_duavs=30"], ["swarm.deployment=uniform"], ["swarm.deployment=ring"],
    ["channel.loss=bernoulli", "channel.loss_p=0.2"], ["sim.trace_every=3"],
    ['faults=[{kind="kill", at=200.0, node=3}]'],
    # a file named but not used: its name is hashed as before, the file is never read
    ["swarm.deployment_file=/nonexistent/dep.csv"],
])
def test_hash_of_a_configuration_without_a_deployment_file_is_unchanged(overrides):
    """Only swarm.deployment = "file" hashes the positions; every other hash is as it was."""
    import hashlib
    import json

    cfg = load_config(overrides=overrides, seed=3)
    d = cfg.to_dict()
    d["sim"].pop("seed")
    blob = json.dumps(d, sort_keys=True, separators=(",", ":"))
    assert cfg.config_hash() == hashlib.sha256(blob.encode()).hexdigest()[:16]

