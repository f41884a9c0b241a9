"""Jargon explained: key meanings and units in config show / explain, terms in the summary."""

from __future__ import annotations

import re
import subprocess
import sys
from dataclasses import fields

from duavnet.cli import main, summary
from duavnet.config import SECTIONS, all_keys, load_config, to_toml
from duavnet.explain import MESSAGES, annotated_toml, explain, key_docs
from duavnet.faults import Fault
from duavnet.simulation import run

CLI = [sys.executable, "-m", "duavnet.cli"]


def test_every_key_has_a_meaning_from_its_dataclass():
    docs = key_docs()
    expected = set(all_keys()) | {f"faults.{f.name}" for f in fields(Fault)}
    assert set(docs) == expected
    assert all(text for text, _ in docs.values())
    assert docs["swarm.eps_d"] == ("Collision threshold of a dUAV (u).", "u")
    assert docs["swarm.speed"][1] == "u/tick" and docs["sim.max_time"][1] == "tick"
    assert docs["mission.beta"][1] == "rad" and docs["swarm.n_duavs"][1] == ""


def test_config_show_comments_every_key_and_still_loads(tmp_path, capsys):
    assert main(["config", "show", "--set", "swarm.n_duavs=7"]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    keys = [i for i, ln in enumerate(lines) if re.match(r"^\w+ = ", ln)]
    n_keys = sum(len(fields(c)) for c in SECTIONS.values())
    assert len(keys) == n_keys
    assert all(lines[i - 1].startswith("# ") for i in keys)  # a comment above each key
    i = lines.index("eps_d = 40.0")
    assert lines[i - 1] == "# Collision threshold of a dUAV (u)."
    f = tmp_path / "shown.toml"
    f.write_text(out)
    cfg = load_config(str(f))
    assert cfg.config_hash() == load_config(overrides=["swarm.n_duavs=7"]).config_hash()
    # only comments were added to the plain TOML
    plain = to_toml(cfg)
    def data(text):
        return [ln for ln in text.splitlines() if not ln.startswith("#")]

    assert data(out) == data(plain)


def test_annotated_faults_keep_their_comments():
    cfg = load_config(overrides=['faults=[{kind = "kill", at = 5, node = 3}]'])
    text = annotated_toml(to_toml(cfg))
    block = text.split("[[faults]]")[1].splitlines()
    assert block[1] == "# kill, cut_link or jam." and block[2] == 'kind = "kill"'


def test_config_explain_a_key_a_section_and_a_misspelt_key():
    p = subprocess.run([*CLI, "config", "explain", "swarm.eps_d"], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0
    assert p.stdout.splitlines()[:4] == [
        "swarm.eps_d", "  default  40.0", "  unit     u (distance unit)",
        "  meaning  Collision threshold of a dUAV (u)."]
    assert "docs/model.md" in p.stdout
    sim = explain("sim")
    assert [ln for ln in sim.splitlines() if ln.startswith("sim.")] == [
        f"sim.{f.name}" for f in fields(SECTIONS["sim"])]
    p = subprocess.run([*CLI, "config", "explain", "swarm.eps_dd"], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 2 and p.stdout == ""
    assert p.stderr.count("\n") == 1 and "Traceback" not in p.stderr
    assert "got 'swarm.eps_dd'" in p.stderr and "did you mean 'swarm.eps_d'?" in p.stderr


def test_summary_explains_converged_w_b_and_message_names():
    rec = run(load_config(overrides=["sim.max_time=300"]))
    assert rec["convergence_time"] != rec["convergence_time"]  # NaN: never converged
    text = summary(rec)
    assert "converged t = - (never)" in text
    assert re.search(r"converged: the first time from which one cluster held every dUAV",
                     text)
    assert "w_B: a dUAV's position on its branch" in text
    for kind in ("BM_A", "BM_D", "CM", "ROTATION"):
        assert rec[f"sent_{kind}"] > 0
        assert f"{kind}: {MESSAGES[kind].split()[0]}" in text
    assert max(len(ln) for ln in text.splitlines()[-20:]) <= 100
