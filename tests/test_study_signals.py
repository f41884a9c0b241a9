"""SIGTERM and SIGINT stop a study the same clean way: stored runs kept, workers gone, a
message that says how many runs are stored and how to continue, exit 143 / 130."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import study_toml

import duavnet.study.runner as study_mod
from duavnet.cli import main
from duavnet.study import load_results, load_study, run_seed, stored_runs


def mid_file(tmp_path: Path, runs: int = 6, max_time: int = 300) -> Path:
    f = tmp_path / "mid.toml"
    f.write_text(study_toml("mid", seed=3, runs=runs, max_time=max_time, n_duavs=6,
                            values=[60, 150]))
    return f


def children(pid: int) -> list[int]:
    """Pids of the processes whose parent is ``pid`` (Linux /proc)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d.name))
    return out


def running(pid: int) -> bool:
    """Whether ``pid`` exists and is not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def assert_complete(out: Path, f: Path) -> None:
    st = load_study(str(f))
    df = load_results(out)
    assert len(df) == st.total_runs and (df["status"] == "ok").all()
    assert all(int(r.seed) == run_seed(st.seed, r.point, int(r.run_index))
               for r in df.itertuples())


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
def test_sigterm_stops_the_workers_and_resume_completes(tmp_path):
    f = mid_file(tmp_path)
    out = tmp_path / "tr"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "duavnet.cli", "study", str(f), "--out",
                             str(out), "--workers", "2", "--quiet"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while len(stored_runs(out)) < 2 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.01)
        kids = children(proc.pid)
        proc.send_signal(signal.SIGTERM)  # the main process only, as `kill -TERM <pid>`
        t0 = time.monotonic()
        err = proc.communicate(timeout=20)[1]
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        for k in children(proc.pid):
            os.kill(k, signal.SIGKILL)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert took < 5, took
    assert len(kids) >= 2  # the two spawn workers (and multiprocessing's resource tracker)
    deadline = time.monotonic() + 5
    while any(running(k) for k in kids) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [k for k in kids if running(k)], "worker processes left behind"
    last = err.strip().splitlines()[-1]
    n, total = len(stored_runs(out)), load_study(str(f)).total_runs
    assert 2 <= n < total, "the study finished before it could be stopped"
    assert last == (f"duavnet: interrupted (SIGTERM): {n} of {total} runs stored in {out}; "
                    f"'duavnet study {f} --out {out} --resume' continues the study"), last
    assert main(["study", str(f), "--out", str(out), "--workers", "1", "--resume",
                 "--quiet"]) == 0
    assert_complete(out, f)


def test_interrupt_says_what_is_stored_and_how_to_continue(tmp_path, capsys, monkeypatch):
    f = mid_file(tmp_path, runs=2, max_time=20)
    out = tmp_path / "cut"
    inline = study_mod.run_inline

    def two_then_ctrl_c(tasks, sink):
        inline(tasks[:2], sink)
        raise KeyboardInterrupt

    monkeypatch.setattr(study_mod, "run_inline", two_then_ctrl_c)
    assert main(["study", str(f), "--out", str(out), "--workers", "1", "--quiet"]) == 130
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err == (f"duavnet: interrupted (SIGINT): 2 of 6 runs stored in {out}; "
                   f"'duavnet study {f} --out {out} --resume' continues the study"), err
    monkeypatch.setattr(study_mod, "run_inline", inline)
    assert main(["study", str(f), "--out", str(out), "--workers", "1", "--resume",
                 "--quiet"]) == 0
    assert_complete(out, f)
    # the SIGTERM handler is only installed while a study runs
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL


class _SignalInFinalizer:
    """Sends ``signum`` to this process from ``__del__``: the handler then runs inside a
    finalizer, where Python prints and ignores any exception it raises (as in pyarrow's
    ``ParquetWriter.__del__`` when SIGTERM arrived during a store)."""

    def __init__(self, signum: int) -> None:
        self.signum = signum

    def __del__(self) -> None:
        os.kill(os.getpid(), self.signum)
        for _ in range(1000):  # bytecodes: the handler runs here, inside __del__
            pass


def _signal_during_second_store(monkeypatch, signum: int) -> list[int]:
    write_row = study_mod.write_row
    stored: list[int] = []

    def store_then_signal(runs_dir, row):
        path = write_row(runs_dir, row)
        stored.append(1)
        if len(stored) == 2:
            _SignalInFinalizer(signum)  # dropped at once: __del__ runs now
        return path

    monkeypatch.setattr(study_mod, "write_row", store_then_signal)
    return stored


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_sigterm_inside_a_finalizer_still_stops_the_study(tmp_path, capsys, monkeypatch):
    """The race of issue 20 item 11, made deterministic: the handler's exception is lost in
    a ``__del__``; the run loop's check of the stop flag still stops the study."""
    f = mid_file(tmp_path, runs=2, max_time=20)
    out = tmp_path / "fin"
    stored = _signal_during_second_store(monkeypatch, signal.SIGTERM)
    rc = main(["study", str(f), "--out", str(out), "--workers", "1", "--quiet"])
    err = capsys.readouterr().err
    assert rc == 128 + signal.SIGTERM, err
    assert len(stored) == 2 == len(stored_runs(out))
    assert err.strip().splitlines()[-1].startswith(
        f"duavnet: interrupted (SIGTERM): 2 of 6 runs stored in {out}")
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_sigint_inherited_as_ignored_still_stops_the_study(tmp_path, capsys, monkeypatch):
    """A study started with ``&`` from a script inherits SIGINT ignored; it installs its own
    handler, and restores the ignored state afterwards."""
    f = mid_file(tmp_path, runs=2, max_time=20)
    out = tmp_path / "ign"
    before = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        stored = _signal_during_second_store(monkeypatch, signal.SIGINT)
        rc = main(["study", str(f), "--out", str(out), "--workers", "1", "--quiet"])
        assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, before)
    err = capsys.readouterr().err
    assert rc == 128 + signal.SIGINT, err
    assert len(stored) == 2 == len(stored_runs(out))
    assert "duavnet: interrupted (SIGINT): 2 of 6 runs stored" in err


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
def test_workers_exit_when_the_study_process_is_killed(tmp_path):
    """SIGKILL of the study process (no clean-up possible): its workers end by themselves."""
    f = mid_file(tmp_path)
    out = tmp_path / "kill"
    proc = subprocess.Popen([sys.executable, "-m", "duavnet.cli", "study", str(f), "--out",
                             str(out), "--workers", "2", "--quiet"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    kids: list[int] = []
    try:
        deadline = time.monotonic() + 120
        while len(stored_runs(out)) < 1 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.01)
        kids = children(proc.pid)
        proc.kill()
        proc.wait()
        assert len(kids) >= 2, kids
        deadline = time.monotonic() + 60  # generous: the machine may be loaded
        while any(running(k) for k in kids) and time.monotonic() < deadline:
            time.sleep(0.05)
        left = [k for k in kids if running(k)]
    finally:
        for k in kids:
            if running(k):
                os.kill(k, signal.SIGKILL)
    assert not left, "worker processes outlived the killed study"
