"""A collection's progress: log lines with whole-number totals off a terminal (a file, a pipe),
at the first report and then about every 10 s of wall time, with a summary line at the end; a
redrawn bar on a terminal (a real pseudo-terminal here)."""

from __future__ import annotations

import fcntl
import io
import os
import re
import struct
import subprocess
import termios
from pathlib import Path

from collect.profile import load_profile
from collect.progress import (
    LOG_EVERY_S,
    LogProgress,
    TerminalProgress,
    episode_note,
    progress_display,
)

SMOKE = load_profile("smoke")
LINE = re.compile(
    r"collect: (?P<done>\d+)/(?P<total>\d+) sim-s \((?P<share>\d+) %\) after (?P<after>\d+) s, "
    r"(?P<rate>\d+) sim-s/s(, about \d+ s left)?(; (?P<note>\S+ \S+ ep \d+ t=\d+s))?"
)
SUMMARY = re.compile(r"collect: done, (?P<done>\d+)/(?P<total>\d+) sim-s in \d+ s, \d+ sim-s/s")


class Clock:
    """Wall time that the test sets: the throttle is checked without waiting for it."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_log_lines_come_at_the_first_report_then_every_ten_seconds() -> None:
    out, clock = io.StringIO(), Clock()
    log = LogProgress(4960.0, out, clock=clock)
    log.update(0.0, None)  # nothing reported yet: no line
    assert out.getvalue() == ""
    # (wall s, simulated s done, note): a line at 1 s (the first report), then at 11 s and 25 s
    for now, done, t in ((1, 50.0, 50.0), (5, 100.0, 100.0), (10.9, 150.5, 150.0),
                         (11, 160.0, None), (20.5, 300.0, 50.0), (25, 410.0, None)):  # fmt: skip
        clock.now = now
        log.update(done, None if t is None else episode_note("train", "d25_av50", 1, t))
    clock.now = 31.0
    log.update(4960.0, None)  # 6 s after the last line: none
    log.close()
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue()
    assert len(lines) == 4
    first, second, third = (LINE.fullmatch(line) for line in lines[:3])
    assert first and second and third, lines
    assert [m["after"] for m in (first, second, third)] == ["1", "11", "25"]
    assert [m["done"] for m in (first, second, third)] == ["50", "160", "410"]  # whole numbers
    assert {m["total"] for m in (first, second, third)} == {"4960"}  # never 4960.0
    assert first["note"] == "d25_av50 train ep 1 t=50s"
    assert third["note"] == "d25_av50 train ep 1 t=50s"  # the latest report from an episode
    assert second["share"] == str(100 * 160 // 4960)
    assert lines[3] == "collect: done, 4960/4960 sim-s in 31 s, 160 sim-s/s"
    assert LOG_EVERY_S == 10.0


def _read_all(fd: int) -> str:
    """What the terminal shows so far."""
    os.set_blocking(fd, False)
    data = b""
    try:
        while chunk := os.read(fd, 4096):
            data += chunk
    except BlockingIOError:  # all of it read
        pass
    finally:
        os.close(fd)
    return data.decode()


def test_a_file_gets_log_lines_and_a_terminal_gets_the_bar(tmp_path: Path) -> None:
    with open(tmp_path / "stderr.txt", "w") as f:
        assert isinstance(progress_display(100.0, f), LogProgress)
    controller, terminal = os.openpty()
    fcntl.ioctl(terminal, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 120, 0, 0))  # 120 columns
    with os.fdopen(terminal, "w") as tty:
        bar = progress_display(4960.0, tty)
        assert isinstance(bar, TerminalProgress)
        bar.update(1210.0, episode_note("baseline", "d25_av50", 0, 250.0))
        bar.close()
        tty.flush()
        drawn = _read_all(controller)
    assert "\r" in drawn  # redrawn in place
    assert "1210/4960" in drawn and "4960.0" not in drawn
    assert "d25_av50 baseline ep 0 t=250s" in drawn


def test_a_collection_off_a_terminal_logs_lines_not_frames(
    smoke_collection: tuple[Path, subprocess.CompletedProcess],
) -> None:
    """The session's smoke collection ran with stderr to a pipe (conftest.smoke_collection)."""
    _, done = smoke_collection
    assert "\r" not in done.stderr
    lines = [line for line in done.stderr.splitlines() if line.startswith("collect:")]
    # every simulated second the profile asks for: training, and two episodes of each other phase
    total = len(SMOKE.scenarios) * (
        SMOKE.train.episodes * SMOKE.train.sim_s
        + (len(SMOKE.phases) - 1) * SMOKE.eval.episodes * SMOKE.sim.sim_s
    )
    assert total == int(total)
    *progress, summary = lines
    assert progress, done.stderr  # the first report made a line
    matches = [LINE.fullmatch(line) for line in progress]
    assert all(matches), progress
    assert {m["total"] for m in matches} == {str(int(total))}
    assert matches[0]["note"] is not None  # the first line is the first report's
    # at most one line per 10 s of the collection's own clock (its "after" seconds, rounded)
    after = [int(m["after"]) for m in matches]
    assert all(b - a >= LOG_EVERY_S - 1 for a, b in zip(after, after[1:], strict=False)), after
    last = SUMMARY.fullmatch(summary)
    assert last and last["done"] == last["total"] == str(int(total)), summary
