"""The faults of issue 23, each against the real parts (libsumo, the Delta log through delta-rs,
DuckDB): odd lake paths, a driver killed alone, SIGTERM and Ctrl-C, damaged checkpoints and
Delta logs, runaway queries, bad profiles, refused collections, stale catalog connections, two
simulations in one process, seeding, and the end line's count."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import time
from pathlib import Path

import pytest
from conftest import run_cli
from test_lake_faults import _hashes, _popen, _tree

from lake.check import check_lake
from lake.layout import TABLES

# --- 1. odd lake paths ---------------------------------------------------------------------------

ODD = "my lake #1 100% données"  # a space, `#`, `%` and non-ASCII letters


def test_a_lake_path_with_a_space_hash_percent_and_accents_works_end_to_end(
    smoke_lake: Path, tmp_path: Path
) -> None:
    """delta-rs percent-encodes the table's URI and its files': every command still finds every
    episode, with the hashes of a plain path."""
    lake = tmp_path / ODD
    subset = ("--phases", "baseline", "--scenarios", "d25_av50")
    done = run_cli("ringlake", "collect", "--profile", "smoke", "--lake", str(lake), *subset)
    assert "done: 2 episode(s) written" in done.stdout, done.stdout
    ours = [h for h in _hashes(lake) if h[1] == "d25_av50"]
    assert ours == [h for h in _hashes(smoke_lake, ("baseline",)) if h[1] == "d25_av50"]
    checked = run_cli("ringlake", "check", "--lake", str(lake), "--hashes")
    assert checked.stdout.strip().splitlines() == [f"{lake}: 2 episodes, 23500 rows: ok"]
    counted = run_cli("ringlake", "sql", "--lake", str(lake), "select count(*) from episodes")
    assert " 2 " in counted.stdout, counted.stdout
    # the summary is the one of the same lake at a plain path
    plain = tmp_path / "plain"
    shutil.copytree(lake, plain)
    summaries = [
        run_cli("ringlake", "summary", "--lake", str(p), "--run", "smoke", "--json").stdout
        for p in (lake, plain)
    ]
    assert summaries[0] == summaries[1] and '"d25_av50": ' in summaries[0]
    out = tmp_path / "reports"
    report = run_cli("ringlake", "report", "--lake", str(lake), "--out", str(out))
    assert (out / "smoke" / "index.html").is_file(), report.stdout
    replay = out / "replay.rrd"
    args = ("--phase", "baseline", "--scenario", "d25_av50", "--episode", "1")
    run_cli("ringlake", "replay", "--lake", str(lake), *args, "--out", str(replay))
    assert replay.stat().st_size > 0
    run_cli("collect", "verify", "--lake", str(lake), "--run", "smoke", *args)


@pytest.mark.parametrize("name", ["a%20b", "why?", "new\nline"])
def test_a_lake_path_the_libraries_cannot_open_is_one_line_and_writes_nothing(
    tmp_path: Path, name: str
) -> None:
    lake = tmp_path / name
    result = run_cli("collect", "run", "--profile", "smoke", "--lake", str(lake), check=False)
    assert result.returncode == 2
    (line,) = result.stderr.strip().splitlines()
    assert "cannot be in a lake's path" in line and "allowed:" in line, line
    assert _tree(tmp_path) == {}


# --- 2. the driver killed alone ------------------------------------------------------------------


def _session(sid: int) -> list[int]:
    """The live processes of session `sid` (a driver started with start_new_session and
    everything it started)."""
    pids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == sid and fields[0] != "Z":  # fields: state, ppid, pgrp, session
            pids.append(int(stat.parent.name))
    return pids


def _log_versions(lake: Path) -> dict[str, int]:
    return {t: len(list((lake / t / "_delta_log").glob("*.json"))) for t in TABLES}


def test_workers_die_within_seconds_of_their_driver_and_commit_nothing_after(
    tmp_path: Path,
) -> None:
    """kill -9 of the driver's pid alone (not its group): its workers and their environment
    processes follow within seconds, nothing is committed after, and the next run resumes."""
    lake = tmp_path / "lake"
    args = ("collect", "run", "--profile", "smoke", "--lake", str(lake))
    args += ("--phases", "baseline", "--scenarios", "d25_av50", "--workers", "1")
    driver = _popen(*args)
    try:
        deadline = time.time() + 300  # a loaded machine: time for the start
        while not list(lake.glob("steps/**/*.inprogress")) and time.time() < deadline:
            time.sleep(0.02)  # an episode is being written (it takes a few seconds)
        assert len(_session(driver.pid)) >= 3, "the driver, its manager and a worker"
        versions = _log_versions(lake)
        os.kill(driver.pid, signal.SIGKILL)
        driver.wait(timeout=10)  # not communicate(): a live orphan would hold its pipes open
        killed = time.time()
        while _session(driver.pid) and time.time() < killed + 5:
            time.sleep(0.05)
        assert _session(driver.pid) == [], "workers outlived their driver by 5 s"
        time.sleep(1)
        assert _log_versions(lake) == versions  # the episode under way never committed
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(driver.pid, signal.SIGKILL)
        driver.stdout.close()
        driver.stderr.close()
    assert check_lake(lake).ok
    run_cli(*args)
    report = check_lake(lake, hashes=True)
    assert report.ok and report.episodes == 2 and not report.notes, report.notes
