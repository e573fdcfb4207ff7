"""A worker process dies with the process that started it, and leaves Ctrl-C to it.

The driver of a collection (`python -m collect run`) holds the run's writer lock, and its
workers write under it. If the driver is killed alone (`kill -9` of its pid, not of its
group), its workers must not go on committing without the lock: each worker asks the kernel
for SIGKILL when its parent dies (Linux's `prctl(PR_SET_PDEATHSIG)`), and elsewhere a watchdog
thread ends it within half a second of its parent's death. What a killed worker leaves is what
any kill -9 leaves: nothing visible, cleared by the run's next collection.

Ctrl-C reaches every process of the terminal's group; a worker ignores it, and the driver,
which owns the interruption, ends its workers with SIGTERM and says so in one line
(`collect.executors`). SIGTERM raises `Stopped` in a worker, so that the episode it was writing
removes its files on the way out (`lake.writer.EpisodeWriter`) before the worker exits.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time

PR_SET_PDEATHSIG = 1  # linux/prctl.h
WATCHDOG_S = 0.5


def _parent_death_signal() -> bool:
    """Ask Linux to SIGKILL this process when its parent ends; False where it cannot."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(WATCHDOG_S)
    os._exit(1)


def die_with_parent(parent: int) -> None:
    """End this process when `parent` (the pid that started it) ends; at once if it already has.

    The parent-death signal follows the thread that started the process: the pool's workers
    and the environment processes are started by their parent's main thread, which lives as
    long as the parent.
    """
    if not _parent_death_signal():
        threading.Thread(target=_watch, args=(parent,), daemon=True, name="orphan-watch").start()
    if os.getppid() != parent:  # the parent died before the signal was asked for
        os._exit(1)


class Stopped(SystemExit):
    """SIGTERM in a worker: leave the job, cleaning up on the way, and exit (code 143)."""


def _stop(signum: int, frame: object) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # once: the clean-up is not interrupted
    raise Stopped(128 + signum)


def start_worker(parent: int) -> None:
    """A worker process's first act: die with `parent`, leave Ctrl-C to it, and clean up on
    SIGTERM (`Stopped`)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _stop)
    die_with_parent(parent)
