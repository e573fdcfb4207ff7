"""How a collection shows its progress over simulated time: a bar on a terminal, log lines off it.

On a terminal (stderr is a TTY) a tqdm bar redraws itself in place. Anywhere else (a file, a
pipe, a CI log, `nohup`) frames drawn with `\\r` pile up on one line, so `LogProgress` writes one
line when the first report arrives, then one about every `LOG_EVERY_S` of wall time, and a
summary line at the end; every figure in them is a whole number.

A line reads
`collect: 1210/4960 sim-s (24 %) after 7 s, 173 sim-s/s, about 22 s left; d25_av50 train ep 2
t=150s` (the last part is the latest report from inside an episode), and the summary
`collect: done, 4960/4960 sim-s in 12 s, 413 sim-s/s`.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

from tqdm import tqdm

LOG_EVERY_S = 10.0  # [s] of wall time between two log lines off a terminal


def episode_note(phase: str, scenario: str, episode: int, t_s: float) -> str:
    """Where a report came from: `d25_av50 train ep 2 t=150s`."""
    return f"{scenario} {phase} ep {episode} t={t_s:.0f}s"


class TerminalProgress:
    """A tqdm bar in simulated seconds, with whole-number totals."""

    def __init__(self, total_s: float, stream: TextIO) -> None:
        self.total_s = round(total_s)
        self._bar = tqdm(
            total=self.total_s,
            unit="sim-s",
            desc="collect",
            file=stream,
            dynamic_ncols=True,
            mininterval=1.0,
            smoothing=0.1,
        )

    def update(self, done_s: float, note: str | None) -> None:
        if note is not None:
            self._bar.set_postfix_str(note, refresh=False)
        self._bar.n = min(round(done_s), self.total_s)
        self._bar.refresh()

    def close(self) -> None:
        self._bar.close()


class LogProgress:
    """One line at the first report, then one every `every_s` of wall time at most (measured
    on `clock`, in seconds), and a summary line on `close()`."""

    def __init__(
        self,
        total_s: float,
        stream: TextIO,
        every_s: float = LOG_EVERY_S,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.total_s = round(total_s)
        self.stream = stream
        self.every_s = every_s
        self.clock = clock
        self._start = clock()
        self._last_line: float | None = None
        self._done_s = 0
        self._note: str | None = None

    def update(self, done_s: float, note: str | None) -> None:
        self._done_s = min(round(done_s), self.total_s)
        self._note = note or self._note
        now = self.clock()
        if self._last_line is None:
            if self._note is None and self._done_s == 0:
                return  # nothing has happened yet: the first line waits for the first report
        elif now - self._last_line < self.every_s:
            return
        self._last_line = now
        self._write(self._line(now))

    def close(self) -> None:
        elapsed = self.clock() - self._start
        self._write(
            f"collect: done, {self._done_s}/{self.total_s} sim-s in {elapsed:.0f} s, "
            f"{self._rate(elapsed)} sim-s/s"
        )

    def _rate(self, elapsed: float) -> int:
        return round(self._done_s / elapsed) if elapsed > 0 else 0

    def _line(self, now: float) -> str:
        elapsed = now - self._start
        share = 100 * self._done_s // self.total_s if self.total_s else 100
        line = f"collect: {self._done_s}/{self.total_s} sim-s ({share} %) after {elapsed:.0f} s"
        rate = self._rate(elapsed)
        line += f", {rate} sim-s/s"
        if rate > 0 and self._done_s < self.total_s:
            line += f", about {round((self.total_s - self._done_s) / rate)} s left"
        return line + (f"; {self._note}" if self._note else "")

    def _write(self, line: str) -> None:
        print(line, file=self.stream, flush=True)


def progress_display(
    total_s: float, stream: TextIO | None = None
) -> TerminalProgress | LogProgress:
    """A bar if `stream` (default: stderr) is a terminal, log lines otherwise."""
    stream = sys.stderr if stream is None else stream
    if stream.isatty():
        return TerminalProgress(total_s, stream)
    return LogProgress(total_s, stream)
