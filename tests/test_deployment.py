"""swarm.deployment = "file": checked rows, a hash of the positions, paths relative to the TOML."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from duavnet.cli import main
from duavnet.config import build_config, load_config, to_toml
from duavnet.deployment import deploy, file_positions
from duavnet.errors import ConfigError

N = 4
GOOD = np.array([[10.0, 20.0, 30.0], [0.0, 0.0, 0.0], [500.0, 500.0, 500.0],
                 [123.456789, 4.5, 250.0]])


def _csv(path: Path, rows=GOOD) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, rows, delimiter=",")
    return path


def _cfg(path, n: int = N, **swarm):
    return build_config({"swarm": {"n_duavs": n, "deployment": "file",
                                   "deployment_file": str(path), **swarm},
                         "sim": {"max_time": 5.0}})


def _error(path, n: int = N) -> str:
    """The message of the ConfigError the run of ``path`` raises (before it starts)."""
    from duavnet.simulation import Simulation

    with pytest.raises(ConfigError) as e:
        Simulation(_cfg(path, n))
    msg = str(e.value)
    assert msg.startswith("swarm.deployment_file: got ")
    assert ".)" not in msg  # one period, never "(... not found.)"
    return msg


# ---------------------------------------------------------------- 2a: checked rows

@pytest.mark.parametrize(("text", "needles"), [
    ("nan,5,6\n1,2,3\n1,2,3\n1,2,3\n", ["row 1: x = nan is not finite", "finite x,y,z"]),
    ("1,2,3\n4000,5,6\n1,2,3\n1,2,3\n",
     ["row 2: x = 4000.0 is outside [0, 500.0]", "within the zone, border included",
      "zone.size = [500.0, 500.0, 500.0]"]),
    ("1,2,3\n1,2,3\n1,-0.5,3\n1,2,3\n", ["row 3: y = -0.5 is outside [0, 500.0]"]),
    ("1,2,3\n1,2,3\n1,2,inf\n1,2,3\n", ["row 3: z = inf is not finite"]),
    ("# header\n1,2,3\n\n1,2,nan\n1,2,3\n1,2,3\n", ["row 2 (line 4): z = nan is not finite"]),
    ("1,2,3\n1,2\n", ["row 2 has 2 value(s): '1,2'", "3 comma-separated coordinates"]),
    ("1,2,3\n1,abc,3\n", ["row 2: y = 'abc' is not a number"]),
    ("1,2,3\n1,2,3\n", ["4 rows of 3 coordinates (swarm.n_duavs = 4)", "shape (2, 3)"]),
])
def test_bad_csv_rows_name_the_key_row_and_coordinate(tmp_path, text, needles):
    f = tmp_path / "dep.csv"
    f.write_text(text)
    msg = _error(f)
    assert repr(str(f)) in msg
    for needle in needles:
        assert needle in msg, (needle, msg)


def test_bad_npy_rows_are_checked_too(tmp_path):
    f = tmp_path / "dep.npy"
    rows = GOOD.copy()
    rows[2, 0] = 4000.0
    np.save(f, rows)
    assert "row 3: x = 4000.0 is outside [0, 500.0]" in _error(f)
    rows[2, 0] = np.nan
    np.save(f, rows)
    assert "row 3: x = nan is not finite" in _error(f)
    np.save(f, np.array(["a", "b"]))
    assert "not real numbers" in _error(f)


def test_the_zone_border_is_inside_and_a_smaller_zone_is_respected(tmp_path):
    f = _csv(tmp_path / "dep.csv")
    assert np.array_equal(deploy(_cfg(f), np.random.default_rng(0)), GOOD)
    small = build_config({"zone": {"size": [500.0, 400.0, 500.0]},
                          "swarm": {"n_duavs": N, "deployment": "file",
                                    "deployment_file": str(f)}})
    with pytest.raises(ConfigError, match=r"row 3: y = 500\.0 is outside \[0, 400\.0\]"):
        deploy(small, np.random.default_rng(0))


def test_missing_file_message_has_one_period(tmp_path):
    msg = _error(tmp_path / "nope.csv")
    assert msg.endswith("(no such file)")
    assert "a readable CSV or .npy file of x,y,z rows" in msg
    assert "directory" in _error(tmp_path)


def test_cli_run_with_a_bad_row_is_one_line_before_the_run(tmp_path, capsys):
    f = tmp_path / "dep.csv"
    f.write_text("1,2,3\nnan,5,6\n1,2,3\n1,2,3\n")
    trace = tmp_path / "t.parquet"
    rc = main(["run", "--set", f"swarm.n_duavs={N}", "--set", "swarm.deployment=file",
               "--set", f"swarm.deployment_file={f}", "--trace", str(trace)])
    err = capsys.readouterr().err
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "swarm.deployment_file" in err and "row 2: x = nan is not finite" in err
    assert not trace.exists()


def test_csv_values_are_those_of_numpy_loadtxt(tmp_path):
    """The reader gives the very floats np.loadtxt gave (records of file deployments unchanged)."""
    rng = np.random.default_rng(4)
    pts = rng.uniform(0, 500, (20, 3))
    f = tmp_path / "dep.csv"
    np.savetxt(f, pts, delimiter=",", fmt="%.17g", header="x,y,z")
    with f.open("a") as fh:
        fh.write("\n# trailing comment\n")
    got = file_positions(_cfg(f, n=20))
    want = np.loadtxt(f, delimiter=",", ndmin=2)
    assert got.tobytes() == want.tobytes()


# ---------------------------------------------------------------- 2b: the hash covers positions

def test_hash_covers_the_positions_not_the_path(tmp_path, monkeypatch):
    f = _csv(tmp_path / "dep.csv")
    a = _cfg(f).config_hash()
    other = GOOD.copy()
    other[0, 0] += 1.0
    g = _csv(tmp_path / "other" / "dep.csv", other)
    assert _cfg(g).config_hash() != a  # another content, same file name
    f2 = _csv(tmp_path / "copy" / "renamed.csv")
    assert _cfg(f2).config_hash() == a  # the same content elsewhere
    np.save(tmp_path / "dep.npy", GOOD)
    assert _cfg(tmp_path / "dep.npy").config_hash() == a  # the same positions as NPY
    monkeypatch.chdir(tmp_path)
    assert _cfg("dep.csv").config_hash() == a
    assert _cfg("./copy/../dep.csv").config_hash() == a
    # the positions still count with the other parameters
    assert _cfg(f, eps_d=41.0).config_hash() != a


def test_hash_and_positions_stay_with_the_configuration(tmp_path):
    """A configuration reads its file once: its runs deploy what its hash covers."""
    from duavnet.simulation import Simulation

    f = _csv(tmp_path / "dep.csv")
    cfg = _cfg(f)
    h = cfg.config_hash()
    other = GOOD.copy()
    other[1] = [1.0, 1.0, 1.0]
    _csv(f, other)
    sim = Simulation(cfg)
    assert np.allclose(sim.kin.pos[:N], GOOD, rtol=0, atol=1e-9)
    assert cfg.config_hash() == h
    fresh = _cfg(f)
    assert fresh.config_hash() != h
    assert np.allclose(Simulation(fresh).kin.pos[:N], other, rtol=0, atol=1e-9)


def test_hash_of_an_unreadable_file_does_not_raise(tmp_path):
    """Planning a study must not fail on a point whose file is missing (its runs fail)."""
    h = _cfg(tmp_path / "missing.csv").config_hash()
    assert len(h) == 16
    f = _csv(tmp_path / "missing.csv")
    assert _cfg(f).config_hash() != h


# ---------------------------------------------------------------- 2c: relative to the TOML file

def _toml(path: Path, dep: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f'[swarm]\nn_duavs = {N}\ndeployment = "file"\n'
                    f'deployment_file = "{dep}"\n[sim]\nmax_time = 5.0\n')
    return path


def test_relative_path_in_a_config_file_is_relative_to_that_file(tmp_path, monkeypatch):
    _csv(tmp_path / "sub" / "dep2.csv")
    cfg_file = _toml(tmp_path / "sub" / "cfg.toml", "dep2.csv")
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(tmp_path / "elsewhere")
    cfg = load_config(Path("..") / "sub" / "cfg.toml")
    assert Path(cfg.swarm.deployment_file).is_absolute()
    assert os.path.samefile(cfg.swarm.deployment_file, tmp_path / "sub" / "dep2.csv")
    assert np.array_equal(file_positions(cfg), GOOD)
    # `config show` output loads from any folder, with the same hash
    shown = tmp_path / "elsewhere" / "shown.toml"
    shown.write_text(to_toml(cfg))
    assert load_config(shown) == cfg and load_config(shown).config_hash() == cfg.config_hash()
    # an absolute path in the file stays as it is
    absolute = _toml(tmp_path / "abs" / "cfg.toml", str(tmp_path / "sub" / "dep2.csv"))
    assert load_config(absolute).swarm.deployment_file == str(tmp_path / "sub" / "dep2.csv")
    assert load_config(cfg_file).config_hash() == load_config(absolute).config_hash()


def test_a_set_override_stays_relative_to_the_working_directory(tmp_path, monkeypatch):
    _csv(tmp_path / "sub" / "dep2.csv")
    _csv(tmp_path / "dep2.csv", GOOD[::-1])
    cfg_file = _toml(tmp_path / "sub" / "cfg.toml", "dep2.csv")
    monkeypatch.chdir(tmp_path)
    cfg = load_config(cfg_file, ["swarm.deployment_file=dep2.csv"])
    assert cfg.swarm.deployment_file == "dep2.csv"
    assert np.array_equal(file_positions(cfg), GOOD[::-1])


def test_cli_run_with_config_in_a_subfolder(tmp_path, monkeypatch, capsys):
    _csv(tmp_path / "sub" / "dep2.csv")
    _toml(tmp_path / "sub" / "cfg.toml", "dep2.csv")
    monkeypatch.chdir(tmp_path)
    assert main(["run", "--config", "sub/cfg.toml"]) == 0, capsys.readouterr().err
    _toml(tmp_path / "sub" / "bad.toml", "nope.csv")
    assert main(["run", "--config", "sub/bad.toml"]) == 2
    err = capsys.readouterr().err
    assert "swarm.deployment_file" in err and str(tmp_path / "sub" / "nope.csv") in err
    assert "(no such file)" in err
