"""Progress bars: on a terminal only, never on --json output, never changing a record."""

from __future__ import annotations

import fcntl
import io
import json
import os
import pty
import select
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path

import pandas as pd
from conftest import study_toml

from duavnet.config import load_config
from duavnet.progress import StudyBar, fmt_duration, study_progress
from duavnet.simulation import run
from duavnet.study import load_study, run_study

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "duavnet.cli"]
#: Generous: how long to wait for the first bar on a loaded machine (s); not a speed claim.
FIRST_BAR_WAIT_S = 120.0


def _pty() -> tuple[int, int]:
    """A pseudo-terminal pair sized 24 x 100, as an interactive terminal is."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    return master, slave


def _read_all(master: int, proc: subprocess.Popen, until: bytes | None = None,
              wait_s: float = 600.0) -> tuple[bytes, float | None]:
    """Bytes from the pty master until the process ends; also when ``until`` first showed (s)."""
    buf, seen, t0 = b"", None, time.monotonic()
    while time.monotonic() - t0 < wait_s:
        ready, _, _ = select.select([master], [], [], 0.2)
        if ready:
            try:
                chunk = os.read(master, 65536)
            except OSError:  # the slave side closed: the process ended
                break
            if not chunk:
                break
            buf += chunk
            if until is not None and seen is None and until in buf:
                seen = time.monotonic() - t0
        elif proc.poll() is not None:
            break
    return buf, seen


class FakeTerminal(io.StringIO):
    """A text stream that says it is a terminal."""

    def isatty(self) -> bool:
        return True


def test_run_bar_appears_at_tick_zero_on_a_pty_before_the_summary():
    master, slave = _pty()
    proc = subprocess.Popen([*CLI, "run", "--set", "sim.max_time=300"], stdin=slave,
                            stdout=subprocess.PIPE, stderr=slave, cwd=ROOT)
    os.close(slave)
    try:
        err, first = _read_all(master, proc, until=b"ticks", wait_s=FIRST_BAR_WAIT_S + 300)
        out = proc.communicate(timeout=300)[0].decode()
    finally:
        os.close(master)
    assert proc.returncode == 0
    assert first is not None and first < FIRST_BAR_WAIT_S, err[-500:]
    text = err.decode("utf-8", "replace")
    frames = [f for f in text.split("\r") if "ticks" in f]
    # the first frame is drawn before the world is built, the next before the first step
    assert "t = 0/300 ticks, building the world" in frames[0], frames[:2]
    assert "t = 0/300 ticks, phase clustering" in frames[1], frames[:2]
    assert any("at most" in f and "left" in f for f in frames)
    assert "duavnet run  seed 0" in out and "0/300 ticks" not in out
    print(f"first bar {first:.2f} s after the command started")


def test_json_on_a_pty_is_the_record_alone():
    master, slave = _pty()
    proc = subprocess.Popen([*CLI, "run", "--json", "--seed", "3", "--set", "sim.max_time=200"],
                            stdin=slave, stdout=slave, stderr=slave, cwd=ROOT)
    os.close(slave)
    try:
        both, _ = _read_all(master, proc)
        proc.wait(timeout=300)
    finally:
        os.close(master)
    assert proc.returncode == 0
    text = both.decode().replace("\r\n", "\n").strip()
    assert "/200 ticks" not in text and "\r" not in text
    rec = json.loads(text)  # stdout and stderr together are exactly one JSON object
    assert rec["seed"] == 3 and rec["end_time"] == 200.0


def test_no_bar_in_a_pipe():
    p = subprocess.run([*CLI, "run", "--set", "sim.max_time=50"], capture_output=True,
                       text=True, timeout=300, cwd=ROOT)
    assert p.returncode == 0 and p.stderr == ""
    assert p.stdout.startswith("duavnet run  seed 0")


def _without_wall(rec: dict) -> str:
    return json.dumps({k: v for k, v in rec.items() if k != "wall_time_s"}, default=str)


def test_progress_does_not_change_records_or_traces(tmp_path):
    for overrides, seed in ((["sim.max_time=300"], 0),
                            (["sim.max_time=150", "channel.loss=bernoulli",
                              "channel.loss_p=0.3"], 5),
                            (["sim.max_time=150", "monitor.source=sensed"], 2)):
        cfg = load_config(overrides=overrides, seed=seed)
        bar = FakeTerminal()
        a = run(cfg, trace=tmp_path / "a.parquet", progress=bar)
        b = run(cfg, trace=tmp_path / "b.parquet")
        assert _without_wall(a) == _without_wall(b)
        assert "ticks" in bar.getvalue() and "run seed" in bar.getvalue()
        pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "a.parquet"),
                                      pd.read_parquet(tmp_path / "b.parquet"))
        pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "a.events.parquet"),
                                      pd.read_parquet(tmp_path / "b.events.parquet"))


def test_run_progress_true_draws_on_stderr(capsys):
    run(load_config(overrides=["sim.max_time=30"]), progress=True)
    cap = capsys.readouterr()
    assert "t = 0/30 ticks" in cap.err and cap.out == ""


TINY = study_toml(seed=11, runs=2, max_time=30)


def test_study_bar_on_a_terminal_and_lines_elsewhere(tmp_path):
    f = tmp_path / "tiny.toml"
    f.write_text(TINY)
    st = load_study(str(f))
    term = FakeTerminal()
    run_study(st, tmp_path / "a", workers=1, progress=term)
    frames = [x for x in term.getvalue().split("\r") if x.strip()]
    assert "study tiny:   0%" in frames[0] and "0/4 runs" in frames[0]
    assert "4/4 runs" in frames[-1] and "0 errors" in frames[-1]
    assert "success" in frames[-1]
    pipe = io.StringIO()
    run_study(st, tmp_path / "b", workers=1, progress=pipe)
    assert "\r" not in pipe.getvalue() and "4/4 runs, 0 errors" in pipe.getvalue()
    assert study_progress("x", 1, 0, io.StringIO()) is None
    assert study_progress("x", 1, 0, None) is None


def test_study_bar_moves_between_completions():
    term = FakeTerminal()
    bar = StudyBar("s", total=3, done=0, stream=term, tick_s=0.01)
    try:
        first = term.getvalue()
        t0 = time.monotonic()  # wait (generously) for the clock thread's redraws
        while term.getvalue().count("\r") < first.count("\r") + 3 and time.monotonic() - t0 < 60:
            time.sleep(0.05)
        assert term.getvalue().count("\r") >= first.count("\r") + 3  # no run finished
        assert "0/3 runs" in term.getvalue().split("\r")[-1]
        bar.update({"status": "error"})
        assert "1/3 runs" in term.getvalue().split("\r")[-1]
        assert "1 error," in term.getvalue().split("\r")[-1]
    finally:
        bar.close()


def test_fmt_duration():
    assert [fmt_duration(s) for s in (0.4, 59.6, 75, 3725, float("nan"))] == [
        "0s", "1m00s", "1m15s", "1h02m", "?"]
