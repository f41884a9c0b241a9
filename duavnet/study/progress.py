"""The plain progress line of a running study."""

from __future__ import annotations

import math
import time
from typing import Any, TextIO

from duavnet.study.parse import _n


# --------------------------------------------------------------------------- progress
def _fmt_duration(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    if s >= 3600:
        return f"{s // 3600}h{s % 3600 // 60:02d}m"
    if s >= 60:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s}s"


class Progress:
    """A one-line progress display: runs done, errors, success so far, time left.

    On a terminal the line is redrawn in place; otherwise a line is printed
    every 5 % of the runs or every 30 s.

    Args:
        name: Study name.
        total: Runs in the plan.
        done: Runs already stored (resume).
        stream: Output stream (stderr), or None for silence.
    """

    def __init__(self, name: str, total: int, done: int, stream: TextIO | None) -> None:
        self.name, self.total, self.done, self.stream = name, total, done, stream
        self.start_done = done
        self.errors = 0
        self.successes = 0
        self.ok = 0
        self.t0 = time.monotonic()
        self._last = 0.0
        self._tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())
        self._step = max(1, total // 20)

    def line(self) -> str:
        """The current progress text."""
        elapsed = time.monotonic() - self.t0
        new = self.done - self.start_done
        left = (self.total - self.done) * elapsed / new if new else math.inf
        succ = f", success {100 * self.successes / self.ok:.0f} %" if self.ok else ""
        return (f"study {self.name}: {self.done}/{self.total} runs, {_n(self.errors, 'error')}"
                f"{succ}, {_fmt_duration(elapsed)} elapsed, {_fmt_duration(left)} left")

    def update(self, row: dict[str, Any]) -> None:
        """Count one finished run and maybe redraw."""
        self.done += 1
        if row.get("status") == "error":
            self.errors += 1
        else:
            self.ok += 1
            self.successes += bool(row.get("success"))
        if self.stream is None:
            return
        now = time.monotonic()
        if self._tty:
            if now - self._last > 0.2 or self.done == self.total:
                self.stream.write("\r" + self.line().ljust(100))
                self.stream.flush()
                self._last = now
        elif (self.done % self._step == 0 or now - self._last > 30 or self.done == self.total):
            self.stream.write(self.line() + "\n")
            self.stream.flush()
            self._last = now

    def close(self) -> None:
        """Finish the in-place line."""
        if self.stream is not None and self._tty:
            self.stream.write("\r" + self.line().ljust(100) + "\n")
            self.stream.flush()
