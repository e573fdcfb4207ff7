"""Faults against the real CLI on the smoke profile: kill -9 and resume, two writers, concurrent
catalog builds, a full and a read-only disk (real tmpfs mounts), and a corpus of bad inputs,
each one line, its exit code, and nothing written."""

from __future__ import annotations

import contextlib
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from conftest import ROOT, run_cli

from collect.__main__ import main as collect_main
from collect.profile import load_profile
from lake import delta
from lake.__main__ import main as lake_main
from lake.catalog import connect
from lake.check import check_lake
from lake.layout import DataFile, new_token
from lake.publish import publish, publish_text
from lake.schema import PHASES, STEPS, VEHICLES
from lake.writer import (
    AlreadyCommitted,
    EpisodeWriter,
    file_sha256,
    retract_episode,
    write_run,
)

SMOKE = load_profile("smoke")
# the smoke run's episodes: each phase's on every scenario (one episodes-table version each)
SMOKE_EPISODES = len(SMOKE.scenarios) * sum(
    SMOKE.train.episodes if phase == "train" else SMOKE.eval.episodes for phase in SMOKE.phases
)


# A one-vehicle, one-step episode: its steps row, vehicles row and episodes record.
ONE_ROW = {"episode": 0, "t": 1.0, "veh": 0, "cls": "HV", "lane": 0, "pos_m": 1.0, "x_m": 0.0,
           "y_m": 0.0, "speed_mps": 1.0, "leader": None, "gap_m": None, "tau_s": 1.0,
           "lane_change": 0, "action": None, "reward": None}  # fmt: skip
ONE_VEHICLE = {"episode": 0, "veh": 0, "veh_id": "v", "cls": "HV", "max_speed_mps": 1.0,
               "depart_lane": 0, "depart_pos_m": 1.0}  # fmt: skip
ONE_RECORD = {"seed": 0, "sim_s": 1.0, "step_s": 1.0, "n_vehicles": 1, "n_av": 0,
              "lane_changes": 0, "wall_s": 0.0}  # fmt: skip


def _hashes(lake: Path, phases: tuple[str, ...] = ("baseline", "eval", "train")) -> list:
    """(phase, scenario, episode, rows, steps_sha256) of every committed episode, from the
    episodes table's Delta log (a collection builds no catalog)."""
    found = []
    for f in delta.committed_files(lake, "episodes"):
        if f.phase in phases:
            record = pq.read_table(f.path(lake, "episodes")).to_pylist()[0]
            found.append((f.phase, f.scenario, f.episode, record["rows"], record["steps_sha256"]))
    return sorted(found)


def _tree(root: Path) -> dict[str, tuple[int, int]]:
    """Every path under `root` with its size and modification time (to see that nothing moved)."""
    return {
        str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in sorted(root.rglob("*"))
    }


def _popen(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", *args], cwd=ROOT, start_new_session=True, text=True,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )  # fmt: skip


def _temps(lake: Path) -> list[Path]:
    return [p for p in lake.rglob("*.inprogress")]


@pytest.fixture
def lake_copy(smoke_lake: Path, tmp_path: Path) -> Path:
    lake = tmp_path / "lake"
    shutil.copytree(smoke_lake, lake)
    return lake


# --- kill -9 at seeded random moments, then resume --------------------------------------------


def test_kill9_during_baseline_and_eval_resumes_to_the_uninterrupted_hashes(
    smoke_lake: Path, lake_copy: Path
) -> None:
    """Training stays as collected; one scenario's baseline and evaluation episodes are
    withdrawn and recollected under two kill -9 at seeded random moments, then resumed."""
    phases = ("baseline", "eval")
    for f in delta.committed_files(lake_copy, "episodes"):
        if f.phase in phases and f.scenario == "d25_av50":
            assert retract_episode(lake_copy, f.run, f.phase, f.scenario, f.episode)
    args = ("collect", "run", "--profile", "smoke", "--lake", str(lake_copy), "--workers", "2")
    args += ("--phases", "baseline,eval", "--scenarios", "d25_av50")
    rng = random.Random(10)
    for _ in range(2):
        proc = _popen(*args)
        deadline = time.time() + 60
        while not _temps(lake_copy) and time.time() < deadline:  # an episode is being written
            time.sleep(0.02)
        time.sleep(rng.uniform(0.0, 1.5))  # then a seeded moment of it, or of what follows
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        report = check_lake(lake_copy)
        assert report.ok, report.problems  # never a damaged or half-visible episode
    run_cli(*args)
    assert _hashes(lake_copy, phases) == _hashes(smoke_lake, phases)
    report = check_lake(lake_copy, hashes=True)
    assert report.ok and not report.notes, (report.problems, report.notes)
    assert not _temps(lake_copy)


def test_kill9_during_training_leaves_a_sound_lake_that_resumes(tmp_path: Path) -> None:
    """Training kills (the `collect` branch extends this to equal hashes once a resumed
    training reproduces its committed episodes): no damaged file, no visible half episode, and
    the resumed collection completes with every episode committed once."""
    lake = tmp_path / "lake"
    args = ("collect", "run", "--profile", "smoke", "--lake", str(lake))
    args += ("--phases", "train", "--scenarios", "d25_av50", "--workers", "1")
    proc = _popen(*args)
    time.sleep(random.Random(11).uniform(5.0, 9.0))
    os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate()
    assert check_lake(lake).ok
    run_cli(*args)
    report = check_lake(lake, hashes=True)
    assert report.ok and report.episodes == 3 and not report.notes, report.notes
    assert sorted(f.episode for f in delta.committed_files(lake, "episodes")) == [0, 1, 2]


# --- two writers -------------------------------------------------------------------------------


def test_a_second_collection_of_a_run_stops_in_one_line(smoke_lake: Path, tmp_path: Path) -> None:
    lake = tmp_path / "lake"
    args = ("collect", "run", "--profile", "smoke", "--lake", str(lake), "--phases", "baseline")
    first = _popen(*args, "--workers", "1")
    deadline = time.time() + 60
    while not (lake / "runs" / "run=smoke" / "writer.lock").exists() and time.time() < deadline:
        time.sleep(0.05)
    time.sleep(1.0)
    second = run_cli(*args, "--workers", "1", check=False)
    assert second.returncode == 1
    (line,) = second.stderr.strip().splitlines()
    assert f"is being written by pid {first.pid} on " in line, line
    assert first.wait(timeout=120) == 0
    assert _hashes(lake) == _hashes(smoke_lake, ("baseline",))


_RACE = """
import sys
from pathlib import Path
import pyarrow as pa
from lake.writer import AlreadyCommitted, EpisodeWriter
from lake.schema import STEPS, VEHICLES
lake, wins = Path(sys.argv[1]), 0
for e in range(20):
    rows = [{"episode": e, "t": 1.0, "veh": 0, "cls": "AV", "lane": 0, "pos_m": 1.0, "x_m": 0.0,
             "y_m": 0.0, "speed_mps": 1.0, "leader": None, "gap_m": None, "tau_s": 1.0,
             "lane_change": 0, "action": None, "reward": None}]
    with EpisodeWriter(lake, "race", "baseline", "s", e) as w:
        w.write_steps(pa.RecordBatch.from_pylist(rows, schema=STEPS))
        vehicles = pa.Table.from_pylist([{"episode": e, "veh": 0, "veh_id": "v", "cls": "AV",
            "max_speed_mps": 1.0, "depart_lane": 0, "depart_pos_m": 1.0}], schema=VEHICLES)
        record = {"seed": 0, "sim_s": 1.0, "step_s": 1.0, "n_vehicles": 1, "n_av": 1,
                  "lane_changes": 0, "wall_s": 0.0}
        try:
            w.commit(vehicles, record)
            wins += 1
        except AlreadyCommitted:
            pass
print(wins)
"""


def test_two_writers_of_the_same_episodes_commit_each_exactly_once(tmp_path: Path) -> None:
    """Past the lock (as two hosts that do not share it would be): the Delta log decides."""
    lake = tmp_path / "lake"
    write_run(lake, "race", {})
    writers = [
        subprocess.Popen(
            [sys.executable, "-c", _RACE, str(lake)],
            cwd=ROOT,
            text=True,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )  # fmt: skip
        for _ in range(2)
    ]
    wins = []
    for w in writers:
        out, err = w.communicate(timeout=120)
        assert w.returncode == 0, err
        wins.append(int(out))
    assert sum(wins) == 20
    for table in ("steps", "vehicles", "episodes"):
        committed = sorted(f.episode for f in delta.committed_files(lake, table))
        assert committed == list(range(20)), table
    # each loser removed its uncommitted files and withdrew its adds: every file on disk is
    # named by a commit, and each table's version holds each episode once
    for table in ("steps", "vehicles", "episodes"):
        on_disk = {
            p.relative_to(lake / table).as_posix() for p in (lake / table).rglob("*.parquet")
        }
        assert on_disk - {p for p in on_disk if "_delta_log" in p} <= delta.named_paths(lake, table)
        assert len(delta.committed_files(lake, table)) == 20
    assert check_lake(lake, hashes=True).ok


def test_a_late_writer_of_a_committed_episode_removes_only_its_own_files(tmp_path: Path) -> None:
    lake = tmp_path / "lake"
    row, vehicle, record = ONE_ROW, ONE_VEHICLE, ONE_RECORD
    first, late = (EpisodeWriter(lake, "r", "baseline", "s", 0) for _ in range(2))
    for w in (first, late):
        w.write_steps(pa.RecordBatch.from_pylist([row], schema=STEPS))
    first.commit(pa.Table.from_pylist([vehicle], schema=VEHICLES), record)
    with pytest.raises(AlreadyCommitted, match="already committed by another writer"):
        late.commit(pa.Table.from_pylist([vehicle], schema=VEHICLES), record)
    files = sorted(p.name for p in lake.rglob("episode-*"))
    assert files == [f"episode-00000-{first.token}.parquet"] * 3
    assert not _temps(lake)


def test_a_retry_after_a_writer_died_mid_commit_takes_the_episode_over(tmp_path: Path) -> None:
    """As a Ray task retried while its first attempt lies dead between its steps and episodes
    commits: the retry commits the episode and withdraws the dead attempt's steps."""
    lake = tmp_path / "lake"
    row, vehicle, record = ONE_ROW, ONE_VEHICLE, ONE_RECORD
    dead = DataFile("r", "baseline", "s", 0, new_token())
    dead.path(lake, "steps").parent.mkdir(parents=True)
    pq.write_table(pa.Table.from_pylist([row], schema=STEPS), dead.path(lake, "steps"))
    delta.commit_file(lake, "steps", dead, file_sha256(dead.path(lake, "steps")), False)
    retry = EpisodeWriter(lake, "r", "baseline", "s", 0)
    retry.write_steps(pa.RecordBatch.from_pylist([row], schema=STEPS))
    retry.commit(pa.Table.from_pylist([vehicle], schema=VEHICLES), record)
    for table in ("steps", "vehicles", "episodes"):
        assert [f.token for f in delta.committed_files(lake, table)] == [retry.token], table
    assert dead.path(lake, "steps").exists()  # withdrawn, not deleted: version 1 names it
    assert check_lake(lake, hashes=True).problems == ["runs/run=r/run.json: missing for run 'r'"]


# --- concurrent catalog builds -------------------------------------------------------------------


def test_concurrent_catalog_builds_each_publish_a_whole_catalog(lake_copy: Path) -> None:
    (lake_copy / "catalog.duckdb").unlink()
    builds = [_popen("lake", "catalog", "--lake", str(lake_copy)) for _ in range(3)]
    for b in builds:
        out, err = b.communicate(timeout=120)
        assert b.returncode == 0 and "wrote" in out, err
    committed = _hashes(lake_copy, PHASES)
    with connect(lake_copy) as con:
        assert con.sql("select count(*) from episodes").fetchall()[0][0] == len(committed)
        assert con.sql("select count(*) from steps").fetchall()[0][0] == sum(
            r[3] for r in committed
        )
    assert sorted(p.name for p in lake_copy.iterdir() if "catalog" in p.name) == ["catalog.duckdb"]


# --- a full disk, a read-only disk -------------------------------------------------------------


@contextlib.contextmanager
def _tmpfs(folder: Path, options: str):
    folder.mkdir(parents=True, exist_ok=True)
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)], capture_output=True
    )
    # the full and read-only disks are the lake's own fault handling: without a tmpfs the test
    # fails (CI runs as root, where the mount works), it never passes unchecked
    assert mounted.returncode == 0, f"cannot mount a tmpfs: {mounted.stderr.decode().strip()}"
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], check=False)


def test_a_full_disk_fails_cleanly_and_resumes_once_space_is_freed(
    smoke_lake: Path, tmp_path: Path
) -> None:
    with _tmpfs(tmp_path / "small", "size=1400k") as lake:
        args = ("collect", "run", "--profile", "smoke", "--lake", str(lake))
        args += ("--phases", "baseline", "--workers", "1")
        full = run_cli(*args, check=False)
        assert full.returncode == 1
        errors = [e for e in full.stderr.strip().splitlines() if not e.startswith("collect:")]
        assert errors and "Traceback" not in full.stderr, full.stderr
        failed = [e for e in errors if e.startswith("failed: baseline")]
        assert failed and all("No space left on device" in e for e in failed), errors
        # the per-job summary comes before anything that may fail after it
        assert errors.index(failed[0]) == 0
        assert not _temps(lake)  # nothing partial left
        report = check_lake(lake)
        assert report.ok, report.problems
        # the end line counts the episodes the lake holds (issue 23, point 12)
        assert f"done: {report.episodes} episode(s) written, 0 already committed" in full.stdout
        subprocess.run(["mount", "-o", "remount,size=64m", str(lake)], check=True)
        run_cli(*args)
        assert _hashes(lake) == _hashes(smoke_lake, ("baseline",))
        report = check_lake(lake, hashes=True)
        assert report.ok and not report.notes, (report.problems, report.notes)


def test_a_read_only_lake_is_one_line_and_untouched(tmp_path: Path) -> None:
    with _tmpfs(tmp_path / "ro", "ro,size=1m") as lake:
        result = run_cli("collect", "run", "--profile", "smoke", "--lake", str(lake), check=False)
        assert result.returncode == 2
        (line,) = result.stderr.strip().splitlines()
        assert "cannot write there (Read-only file system)" in line
        assert not any(lake.iterdir())
        result = run_cli("lake", "catalog", "--lake", str(lake), check=False)
        assert result.returncode == 2 and "no lake here" in result.stderr


# --- the shell and a moved lake ----------------------------------------------------------------


def test_the_shell_answers_dot_commands_and_refuses_writes(lake_copy: Path, tmp_path: Path) -> None:
    moved = tmp_path / "it's moved"  # a quote in the path is quoted, never pasted into SQL
    lake_copy.rename(moved)  # the catalog's paths are relative: a moved lake keeps working
    script = (
        ".tables\n.schema episodes\n.help\nselect count(*) as n\nfrom episodes;\n"
        "copy (select 1) to 'x.csv';\n.nosuch\n"
    )
    result = subprocess.run(
        [sys.executable, "-m", "lake", "shell", "--lake", str(moved)], input=script,
        capture_output=True, text=True, cwd=tmp_path, timeout=60,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    out = result.stdout
    assert "episodes" in out and "steps" in out and "lake_files" in out  # .tables
    assert "steps_sha256 VARCHAR" in out  # .schema
    assert ".schema NAME" in out  # .help
    assert str(SMOKE_EPISODES) in out
    assert "error: COPY statements are refused" in out
    assert "error: unknown command '.nosuch'" in out
    assert not (moved / "x.csv").exists()


# --- bad input: one line, its exit code, nothing written -----------------------------------------

# (command, arguments with {lake} = a copy of the smoke lake, {empty} = an empty folder,
#  {file} = a regular file, {missing} = a path that does not exist; expected text; exit code)
BAD_INPUTS = [
    ("lake", ["check", "--lake", "{missing}"], "no lake here", 1),
    ("lake", ["check", "--lake", "{empty}"], "no lake here", 1),
    ("lake", ["check", "--lake", "{file}"], "a file, not a lake folder", 2),
    ("lake", ["catalog", "--lake", "{missing}/deep"], "no lake here", 2),
    ("lake", ["catalog", "--lake", "{empty}"], "no lake here", 2),
    ("lake", ["catalog", "--lake", "{file}"], "a file, not a lake folder", 2),
    ("lake", ["catalog", "--lake", "{lake}", "--as-of", "-1"], "versions start at 0", 2),
    ("lake", ["catalog", "--lake", "{lake}", "--as-of", "x"], "is not a table version", 2),
    (
        "lake",
        ["catalog", "--lake", "{lake}", "--as-of", "999"],
        f"has versions 0 to {SMOKE_EPISODES}",
        2,
    ),
    ("lake", ["sql", "--lake", "{lake}", "--max-rows", "-1", "select 1"], "at least 1", 2),
    ("lake", ["sql", "--lake", "{lake}", "--max-rows", "0", "select 1"], "at least 1", 2),
    ("lake", ["sql", "--lake", "{lake}", "--max-rows", "x", "select 1"], "whole number", 2),
    ("lake", ["sql", "--lake", "{lake}", "copy (select 1) to '{lake}/x.csv'"], "COPY", 2),
    (
        "lake",
        [
            "sql",
            "--lake",
            "{lake}",
            "copy (select 1 as x) to '{lake}/episodes/run=smoke/x.parquet'",
        ],
        "COPY statements are refused",
        2,
    ),
    ("lake", ["sql", "--lake", "{lake}", "copy steps to '{empty}/x.csv'"], "COPY", 2),
    ("lake", ["sql", "--lake", "{lake}", "select * from read_text('/etc/passwd')"], "disabled", 2),
    ("lake", ["sql", "--lake", "{lake}", "select * from read_csv('{file}')"], "disabled", 2),
    ("lake", ["sql", "--lake", "{lake}", "select * from glob('/*')"], "disabled", 2),
    ("lake", ["sql", "--lake", "{lake}", "select * from read_text('{lake}/../f')"], "disabled", 2),
    ("lake", ["sql", "--lake", "{lake}", "attach '{empty}/x.db'"], "ATTACH statements", 2),
    ("lake", ["sql", "--lake", "{lake}", "create table x as select 1"], "CREATE statements", 2),
    ("lake", ["sql", "--lake", "{lake}", "drop view steps"], "DROP statements", 2),
    ("lake", ["sql", "--lake", "{lake}", "delete from lake_files"], "DELETE statements", 2),
    ("lake", ["sql", "--lake", "{lake}", "set enable_external_access = true"], "SET", 2),
    ("lake", ["sql", "--lake", "{lake}", "install httpfs"], "refused", 2),
    ("lake", ["sql", "--lake", "{lake}", "export database '{empty}/x'"], "EXPORT", 2),
    ("lake", ["sql", "--lake", "{lake}", "select 1; copy steps to 'x.csv'"], "COPY", 2),
    ("lake", ["sql", "--lake", "{lake}", "select * from nosuch"], "nosuch", 2),
    ("lake", ["sql", "--lake", "{lake}", "selec 1"], "syntax error", 2),
    ("lake", ["sql", "--lake", "{lake}", ""], "no statement", 2),
    ("lake", ["sql", "--lake", "{empty}", "select 1"], "no catalog", 2),
    ("lake", ["sql", "--lake", "{file}", "select 1"], "a file, not a lake folder", 2),
    ("lake", ["shell", "--lake", "{missing}"], "no catalog", 2),
    ("lake", [], "a command is needed: one of check, catalog, sql, shell", 2),
    ("lake", ["chek"], "invalid choice", 2),
    ("lake", ["check", "--bogus"], "unrecognized arguments", 2),
    ("lake", ["sql"], "required: query", 2),
    ("collect", ["run", "--lake", "{file}"], "a file, not a lake folder", 2),
    ("collect", ["run", "--lake", "{empty}", "--run", "Bad-Name"], "a-z, 0-9 and _", 2),
    ("collect", ["run", "--lake", "{empty}", "--run", "../x"], "--run", 2),
    ("collect", ["run", "--lake", "{empty}", "--run", "a=b"], "--run", 2),
    ("collect", ["run", "--lake", "{empty}", "--workers", "0"], "at least 1", 2),
    ("collect", ["run", "--lake", "{empty}", "--profile", "nosuch"], "nosuch", 2),
    ("collect", ["run", "--lake", "{empty}", "--phases", "bogus"], "not a phase", 2),
    ("collect", ["run", "--lake", "{empty}", "--scenarios", "d25"], "d25", 2),
    ("collect", ["run", "--bogus"], "unrecognized arguments", 2),
    ("collect", ["bogus"], "invalid choice", 2),
    (
        "collect",
        [
            "verify",
            "--lake",
            "{lake}",
            "--run",
            "smoke",
            "--phase",
            "eval",
            "--scenario",
            "d25_av50",
            "--episode",
            "99",
        ],
        "not committed",
        2,
    ),  # fmt: skip
    (
        "collect",
        [
            "verify",
            "--lake",
            "{missing}",
            "--run",
            "smoke",
            "--phase",
            "baseline",
            "--scenario",
            "d25_av50",
            "--episode",
            "0",
        ],
        "not committed",
        2,
    ),  # fmt: skip
    (
        "collect",
        [
            "verify",
            "--lake",
            "{lake}",
            "--run",
            "smoke",
            "--phase",
            "evl",
            "--scenario",
            "d25_av50",
            "--episode",
            "0",
        ],
        "invalid choice",
        2,
    ),  # fmt: skip
]


@pytest.fixture(scope="module")
def world(smoke_lake: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("bad-inputs")
    shutil.copytree(smoke_lake, root / "lake")
    (root / "empty").mkdir()
    (root / "file").write_text("not a lake\n")
    return {"root": root, "lake": root / "lake", "empty": root / "empty", "file": root / "file"}


@pytest.mark.parametrize(
    ("command", "args", "expected", "code"),
    BAD_INPUTS,
    ids=[f"{c}-{i:02d}" for i, (c, *_) in enumerate(BAD_INPUTS)],
)
def test_bad_input_is_one_line_and_writes_nothing(
    world: dict[str, Path], command: str, args: list[str], expected: str, code: int, capsys
) -> None:
    paths = {k: str(v) for k, v in world.items()} | {"missing": str(world["root"] / "missing")}
    argv = [a.format(**paths) for a in args]
    before = _tree(world["root"])
    main = lake_main if command == "lake" else collect_main
    try:
        got = main(argv)
    except SystemExit as e:  # argparse's own exit (usage errors)
        got = e.code
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert got == code, (captured.out, captured.err)
    assert len(lines) == 1 and expected in lines[0], lines
    assert "Traceback" not in captured.err
    assert _tree(world["root"]) == before  # nothing written, nothing created
    assert not (world["root"] / "missing").exists()
    assert len(BAD_INPUTS) >= 40


def test_damaged_files_of_every_table_are_each_reported(lake_copy: Path) -> None:
    """A flipped byte in a page, a footer, an episodes record, a vehicles file, and a Delta
    commit: `lake check` names each and exits 1, never a traceback."""
    files = {t: delta.committed_files(lake_copy, t) for t in ("steps", "vehicles", "episodes")}
    targets = [
        (files["steps"][0].path(lake_copy, "steps"), 200),  # inside the first data page
        (files["steps"][1].path(lake_copy, "steps"), -12),  # the footer
        (files["episodes"][2].path(lake_copy, "episodes"), 300),
        (files["vehicles"][3].path(lake_copy, "vehicles"), 150),
    ]
    for path, offset in targets:
        data = bytearray(path.read_bytes())
        data[offset] ^= 0xFF
        path.write_bytes(bytes(data))
    log = lake_copy / "vehicles" / "_delta_log" / "00000000000000000005.json"
    log.write_text(log.read_text()[:-40])
    for mode in ([], ["--hashes"]):
        result = run_cli("lake", "check", "--lake", str(lake_copy), *mode, check=False)
        assert result.returncode == 1 and "Traceback" not in result.stderr, result.stderr
        problems = [line for line in result.stdout.splitlines() if line.startswith("problem:")]
        for path, _ in targets[:3]:
            assert any(path.name in p for p in problems), (path, problems)
        assert any("00000000000000000005.json" in p for p in problems), problems


def test_an_unknown_token_file_in_a_table_is_a_note_and_invisible(lake_copy: Path) -> None:
    """A file written into a table folder by hand (or a dead writer) is named by no commit."""
    stray = DataFile("smoke", "baseline", "d25_av50", 7, new_token()).path(lake_copy, "steps")
    shutil.copy(delta.committed_files(lake_copy, "steps")[0].path(lake_copy, "steps"), stray)
    result = run_cli("lake", "check", "--lake", str(lake_copy))
    assert "no commit names it" in result.stdout
    with connect(lake_copy) as con:
        assert con.sql("select count(*) from steps where episode = 7").fetchall()[0][0] == 0


def test_publish_leaves_the_old_file_or_the_new_one_and_nothing_else(tmp_path: Path) -> None:
    final = tmp_path / "out.txt"
    publish_text(final, "old")

    def dies(temp: Path) -> None:
        temp.write_text("half")
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError, match="No space left"):
        publish(final, dies)
    assert final.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["out.txt"]
    publish_text(final, "second", replace=False)  # the first writer's file is kept
    assert final.read_text() == "old"
    publish_text(final, "new")
    assert final.read_text() == "new" and [p.name for p in tmp_path.iterdir()] == ["out.txt"]
