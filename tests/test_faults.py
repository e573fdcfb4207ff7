"""The faults of issue 23, each against the real parts (libsumo, the Delta log through delta-rs,
DuckDB): odd lake paths, a driver killed alone, SIGTERM and Ctrl-C, damaged checkpoints and
Delta logs, runaway queries, bad profiles, refused collections, stale catalog connections, two
simulations in one process, seeding, and the end line's count."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import pytest
from conftest import ROOT, run_cli
from test_lake_faults import _hashes, _popen, _tree

from lake import delta
from lake.__main__ import main as lake_main
from lake.check import check_lake
from lake.layout import TABLES
from lake.writer import retract_episode


@pytest.fixture
def lake_copy(smoke_lake: Path, tmp_path: Path) -> Path:
    lake = tmp_path / "lake"
    shutil.copytree(smoke_lake, lake)
    return lake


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


# --- 3. SIGTERM and Ctrl-C -----------------------------------------------------------------------


def _signal(proc: subprocess.Popen, ready, signum: int) -> float:
    """Send `signum` to `proc` once `ready()` (Ctrl-C to the whole group, as a terminal does;
    SIGTERM to the process alone, as `kill` does); when it was sent (time.monotonic())."""
    deadline = time.time() + 300
    while not ready() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.005)
    assert proc.poll() is None, f"ended before it was interrupted: {proc.communicate()}"
    if signum == signal.SIGINT:
        os.killpg(proc.pid, signum)
    else:
        os.kill(proc.pid, signum)
    return time.monotonic()


def _interrupt(args: tuple[str, ...], ready, signum: int) -> tuple[int, list[str]]:
    """Start `python -m *args`, send `signum` once `ready()` (see `_signal`); its exit code and
    stderr lines (without the progress lines)."""
    proc = _popen(*args)
    try:
        _signal(proc, ready, signum)
        _, err = proc.communicate(timeout=120)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    return proc.returncode, [e for e in err.splitlines() if e and not e.startswith("collect: ")]


def _leftovers(root: Path) -> list[str]:
    """Temporary files of any writer under `root` (lake files, the catalog and its WAL or
    spill folder, reports, replays)."""
    return [
        str(p.relative_to(root))
        for p in root.rglob("*")
        if p.name.endswith((".inprogress", ".partial", ".wal", ".tmp")) or ".inprogress." in p.name
    ]


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_an_interrupted_collection_is_one_line_leaves_nothing_and_resumes(
    smoke_lake: Path, tmp_path: Path, signum: int
) -> None:
    lake = tmp_path / "lake"
    args = ("ringlake", "collect", "--profile", "smoke", "--lake", str(lake))
    args += ("--phases", "baseline", "--scenarios", "d25_av50", "--workers", "1")
    code, errors = _interrupt(args, lambda: any(lake.glob("steps/**/.*.inprogress")), signum)
    assert code == 128 + signum
    assert len(errors) == 1 and "interrupted" in errors[0], errors
    assert _leftovers(lake) == []
    assert check_lake(lake).ok
    assert not (lake / "catalog.duckdb").exists()  # an interrupted collection is not catalogued
    run_cli(*args)
    assert _leftovers(lake) == []
    ours = [h for h in _hashes(lake) if h[1] == "d25_av50"]
    assert ours == [h for h in _hashes(smoke_lake, ("baseline",)) if h[1] == "d25_av50"]


_STOPPED_JOB = """
import os, signal, sys
from pathlib import Path
import pyarrow.parquet as pq
from deltalake import DeltaTable
from collect.jobs import Job, init_worker, run_job
from collect.profile import load_profile
from lake import delta
from lake.writer import EpisodeWriter, prepare_run, write_run
lake, arg = Path(sys.argv[1]), sys.argv[2]
write_run(lake, "smoke", {{}})
prepare_run(lake, "smoke")
init_worker(None, "process", os.getppid())  # a pool worker's set-up: SIGTERM raises Stopped

def at(frame):  # whether the function `frame` runs, about to return, is the moment
{at}

def sigterm_at(frame, event, _):
    if event == "return" and at(frame):
        sys.setprofile(None)
        os.kill(os.getpid(), signal.SIGTERM)

sys.setprofile(sigterm_at)
run_job(load_profile("smoke"), lake, "smoke", Job("baseline", "d25_av50", (0,)))
"""


def _stopped_job(tmp_path: Path, at: str, arg: str) -> Path:
    """A baseline episode run as a pool worker runs it, SIGTERM sent to itself the first time a
    returning function's frame makes `at` (the body of `at(frame)`, which sees `arg`) true; its
    lake. The job must end as a stopped worker does, with 143."""
    lake = tmp_path / "lake"
    script = tmp_path / "stopped.py"
    script.write_text(_STOPPED_JOB.format(at=textwrap.indent(textwrap.dedent(at), "    ")))
    result = subprocess.run(
        [sys.executable, str(script), str(lake), arg], cwd=ROOT, capture_output=True,
        text=True, env=os.environ | {"PYTHONPATH": str(ROOT)}, timeout=300,
    )  # fmt: skip
    assert result.returncode == 143, result.stderr
    return lake


@pytest.mark.parametrize("returning", ["file", "writer"])
def test_sigterm_before_the_owner_holds_its_episode_writer_leaves_no_file(
    tmp_path: Path, returning: str
) -> None:
    """The race once seen under load: SIGTERM in a worker as the steps file's ParquetWriter was
    made (`file`), or as the EpisodeWriter returned to its owner (`writer`), left the hidden
    `.inprogress` file, no owner's `with` or `except` holding the writer yet."""
    at = """
        returning = {"writer": EpisodeWriter, "file": pq.ParquetWriter}[arg]
        return frame.f_code is returning.__init__.__code__
    """
    assert _leftovers(_stopped_job(tmp_path, at, returning)) == []


@pytest.mark.parametrize("table", ["steps", "episodes"])
def test_sigterm_as_a_commit_returns_keeps_every_file_the_log_names(
    tmp_path: Path, table: str
) -> None:
    """A SIGTERM that lands after a table's commit went through and before `commit_file`
    returned (the writer has not marked it committed): the abort removed the file the log
    names, so the steps table named a missing file (`steps`) or a committed episode lost its
    record's file (`episodes`). Every file a commit names stays; the lake checks sound, and the
    episode is committed exactly when its record's commit went through."""
    at = """
        caller = frame.f_back  # the commit went through; commit_file has not returned yet
        return (
            frame.f_code is DeltaTable.create_write_transaction.__code__
            and caller.f_code is delta.commit_file.__code__
            and caller.f_locals["table"] == arg
        )
    """
    lake = _stopped_job(tmp_path, at, table)
    report = check_lake(lake, hashes=True)
    assert report.ok, report.problems
    committed = delta.record_of(lake, ("smoke", "baseline", "d25_av50", 0)) is not None
    assert committed == (table == "episodes")
    assert _leftovers(lake) == []


def test_an_interrupted_catalog_keeps_the_old_one_and_leaves_no_temporary_files(
    lake_copy: Path,
) -> None:
    before = (lake_copy / "catalog.duckdb").read_bytes()
    args = ("ringlake", "catalog", "--lake", str(lake_copy))
    code, errors = _interrupt(
        args, lambda: any(lake_copy.glob(".catalog.duckdb.*")), signal.SIGTERM
    )
    assert code == 143 and len(errors) == 1 and "interrupted (SIGTERM)" in errors[0], errors
    assert _leftovers(lake_copy) == []
    assert (lake_copy / "catalog.duckdb").read_bytes() == before
    run_cli(*args)


def test_an_interrupted_report_and_replay_are_one_line_and_leave_nothing_partial(
    lake_copy: Path, tmp_path: Path
) -> None:
    out = tmp_path / "reports"
    args = ("ringlake", "report", "--lake", str(lake_copy), "--out", str(out))
    code, errors = _interrupt(args, lambda: (out / "smoke" / "figures").is_dir(), signal.SIGINT)
    assert code == 130 and len(errors) == 1 and "interrupted (SIGINT)" in errors[0], errors
    assert _leftovers(out) == []
    replay = tmp_path / "replay.rrd"
    args = ("ringlake", "replay", "--lake", str(lake_copy), "--out", str(replay))
    partial = replay.with_name(replay.name + ".partial")
    code, errors = _interrupt(args, partial.exists, signal.SIGTERM)
    assert code == 143 and len(errors) == 1 and "interrupted (SIGTERM)" in errors[0], errors
    assert not replay.exists() and _leftovers(tmp_path) == []
    run_cli(*args)
    assert replay.stat().st_size > 0


# --- 4. a damaged checkpoint ---------------------------------------------------------------------


def test_a_truncated_or_altered_checkpoint_is_named_in_one_line(
    smoke_lake: Path, tmp_path: Path
) -> None:
    from collect.checkpoint import CheckpointDamaged, digest_path, read_checkpoint

    original = smoke_lake / "checkpoints/run=smoke/scenario=d25_av50/episode-00003.pt"
    assert read_checkpoint(original)["trained"] == 3
    for name, damage in (("truncated", lambda b: b[: len(b) // 2]), ("flipped", _flip)):
        folder = tmp_path / name / "run=smoke" / "scenario=d25_av50"
        folder.mkdir(parents=True)
        path = folder / original.name
        path.write_bytes(damage(original.read_bytes()))
        shutil.copy(digest_path(original), digest_path(path))
        with pytest.raises(CheckpointDamaged) as caught:
            read_checkpoint(path)
        message = str(caught.value)
        assert "\n" not in message and "scenario=d25_av50/episode-00003.pt: damaged" in message


def _flip(data: bytes) -> bytes:
    """One byte changed in the middle of the file (inside a tensor's storage)."""
    i = len(data) // 2
    return data[:i] + bytes([data[i] ^ 0x40]) + data[i + 1 :]


def test_a_damaged_final_checkpoint_is_rebuilt_from_the_lake_to_the_same_hashes(
    smoke_lake: Path, lake_copy: Path
) -> None:
    """The evaluation needs the final checkpoint: the training resumes from the older one,
    plays its last committed episode again (checked against the lake), rewrites the checkpoint,
    and the evaluation gives the hashes of the uninterrupted run."""
    import torch

    from collect.checkpoint import read_checkpoint

    final = lake_copy / "checkpoints/run=smoke/scenario=d25_av50/episode-00003.pt"
    final.write_bytes(_flip(final.read_bytes()))
    for f in delta.committed_files(lake_copy, "episodes"):
        if f.phase == "eval" and f.scenario == "d25_av50":
            assert retract_episode(lake_copy, f.run, f.phase, f.scenario, f.episode)
    args = ("collect", "run", "--profile", "smoke", "--lake", str(lake_copy), "--workers", "1")
    done = run_cli(*args, "--phases", "train,eval", "--scenarios", "d25_av50")
    notes = [e for e in done.stderr.splitlines() if e.startswith("note: ")]
    assert len(notes) == 1 and "episode-00003.pt: damaged" in notes[0], done.stderr
    assert "2 episode(s) written, 3 already committed" in done.stdout, done.stdout
    assert _hashes(lake_copy, ("train", "eval")) == _hashes(smoke_lake, ("train", "eval"))
    # rewritten, sound, with the uninterrupted run's networks (torch names the archive after
    # its temporary file, so the bytes themselves differ)
    rebuilt = read_checkpoint(final)
    uninterrupted = read_checkpoint(smoke_lake / final.relative_to(lake_copy))
    for part in ("online", "target"):
        for name, tensor in uninterrupted[part].items():
            assert torch.equal(rebuilt[part][name], tensor), (part, name)


# --- 5. a damaged Delta log ----------------------------------------------------------------------


def _truncate(lake: Path) -> str:
    path = lake / "episodes/_delta_log/00000000000000000001.json"
    path.write_bytes(path.read_bytes()[:100])
    return "episodes/_delta_log/00000000000000000001.json"


def _invalid(lake: Path) -> str:
    path = lake / "steps/_delta_log/00000000000000000002.json"
    path.write_text('{"add": ["not", "an", "action"]}\n')
    return "steps/_delta_log/00000000000000000002.json"


def _missing_checkpoint(lake: Path) -> str:
    delta.open_table(lake, "vehicles").create_checkpoint()
    (checkpoint,) = (lake / "vehicles/_delta_log").glob("*.checkpoint.parquet")
    checkpoint.unlink()
    delta._OPEN.clear()  # this process opened it: forget it, as a new process would
    return f"vehicles/_delta_log/{checkpoint.name}"


@pytest.mark.parametrize("damage", [_truncate, _invalid, _missing_checkpoint])
def test_a_damaged_delta_log_is_one_line_naming_the_table_and_file(lake_copy: Path, damage) -> None:
    named = damage(lake_copy)
    before = _tree(lake_copy)
    for command in ("catalog", "check"):
        result = run_cli("ringlake", command, "--lake", str(lake_copy), check=False)
        assert result.returncode == 1 and "Traceback" not in result.stderr, result.stderr
        lines = (result.stdout + result.stderr).strip().splitlines()
        if command == "catalog":
            (line,) = lines
        else:
            (line, verdict) = lines  # the one problem and the verdict: no false notes
            assert verdict.endswith("1 problem(s)"), lines
        assert named in line, lines
    assert _tree(lake_copy) == before


# --- 6. a runaway query --------------------------------------------------------------------------

RUNAWAY = "select count(*) from steps a, steps b where a.speed_mps < b.speed_mps"  # 10^11 pairs


def _reads_steps(pid: int) -> bool:
    """Whether process `pid` has a steps file open: DuckDB is running the query."""
    try:
        return any("/steps/" in os.readlink(fd) for fd in Path(f"/proc/{pid}/fd").iterdir())
    except OSError:  # a descriptor closed while listed
        return False


def _spill_folders(pid: int) -> list[Path]:
    """The default spill folders of process `pid` (`lake.catalog.session_temp_directory`)."""
    return list(Path(tempfile.gettempdir()).glob(f"ringlake-duckdb-{pid}-*"))


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_a_runaway_query_ends_within_seconds_of_ctrl_c_or_sigterm_in_one_line(
    smoke_lake: Path, signum: int
) -> None:
    """DuckDB runs the query in a worker thread: the main thread takes the signal at once and
    cancels it (`interrupt()`); before, the query ran on until its end, minutes here."""
    proc = _popen("ringlake", "sql", "--lake", str(smoke_lake), RUNAWAY)
    try:
        sent = _signal(proc, lambda: _reads_steps(proc.pid), signum)
        _, err = proc.communicate(timeout=30)
        took = time.monotonic() - sent
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 128 + signum, err
    (line,) = err.strip().splitlines()
    assert line.startswith(f"interrupted ({signal.Signals(signum).name})"), line
    # 0.1 to 0.3 s on an idle machine; 5 s leaves room for a loaded one where tests run niced
    assert took < 5, f"exited {took:.1f} s after the signal"
    assert _spill_folders(proc.pid) == []


class _Prompt:
    """A `ringlake shell` driven through pipes, as a terminal's user would."""

    def __init__(self, lake: Path) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "lake", "shell", "--lake", str(lake)], cwd=ROOT,
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            start_new_session=True,
        )  # fmt: skip
        self.out = b""

    def send(self, text: str) -> None:
        self.proc.stdin.write(text.encode())
        self.proc.stdin.flush()

    def until(self, text: str, within_s: float) -> str:
        """The output up to `text`, which must come within `within_s` seconds."""
        deadline = time.monotonic() + within_s
        while text.encode() not in self.out:
            left = deadline - time.monotonic()
            assert left > 0, f"no {text!r} within {within_s} s: {self.out.decode()!r}"
            os.set_blocking(self.proc.stdout.fileno(), False)
            time.sleep(min(left, 0.01))
            self.out += self.proc.stdout.read() or b""
        seen, _, self.out = self.out.partition(text.encode())
        return seen.decode() + text


def test_ctrl_c_in_the_shell_cancels_the_statement_or_drops_the_typed_one_and_keeps_the_prompt(
    smoke_lake: Path,
) -> None:
    """Ctrl-C cancels the running statement within seconds, then drops a half-typed one;
    each time one line and the prompt back, and the shell answers the next statement."""
    shell = _Prompt(smoke_lake)
    cancelled = "interrupted: the statement was cancelled\nlake> "
    try:
        shell.until("lake> ", 120)
        shell.send(RUNAWAY.replace(" where", "\n where") + ";\n")  # over two lines
        _signal(shell.proc, lambda: _reads_steps(shell.proc.pid), signal.SIGINT)
        shell.until(cancelled, 5)
        shell.send("select 41\n")
        shell.until("  ... ", 10)  # waiting for the rest of the statement
        os.kill(shell.proc.pid, signal.SIGINT)
        shell.until(cancelled, 5)
        shell.send("select 42 as answer;\n")  # not `select 41 select 42 ...`
        assert "│     42 │" in shell.until("lake> ", 10)
        shell.send(".quit\n")
        assert shell.proc.wait(timeout=10) == 0
        assert shell.proc.stderr.read() == b""
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(shell.proc.pid, signal.SIGKILL)
        for pipe in (shell.proc.stdin, shell.proc.stdout, shell.proc.stderr):
            pipe.close()


def test_sql_and_shell_set_a_memory_limit_and_a_temp_directory_and_refuse_bad_ones(
    smoke_lake: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """By default half the memory DuckDB sees and a spill folder of the session's own; flags
    change them; a bad value is one line naming what is allowed, exit 2, nothing created."""
    import duckdb

    settings = "select current_setting('memory_limit') || ' ' || current_setting('temp_directory')"
    show = ("lake", "sql", "--lake", str(smoke_lake), "--format", "csv", settings)
    with duckdb.connect() as con:
        con.execute("set memory_limit = '50%'")
        half = con.sql(settings).fetchall()[0][0].rsplit(" ", 1)[0]
    limit, folder = run_cli(*show).stdout.splitlines()[1].rsplit(" ", 1)
    assert limit == half
    assert Path(folder).parent == Path(tempfile.gettempdir())
    assert Path(folder).name.startswith("ringlake-duckdb-") and not Path(folder).exists()
    spill = tmp_path / "spill"
    shell = subprocess.run(
        [sys.executable, "-m", "lake", "shell", "--lake", str(smoke_lake), "--memory-limit", "1GB",
         "--temp-directory", str(spill)], input=f"{settings};\n", cwd=ROOT, capture_output=True,
        text=True, check=True,
    )  # fmt: skip
    assert f"953.6 MiB {spill}" in shell.stdout, shell.stdout  # 10^9 bytes
    a_file = tmp_path / "a-file"
    a_file.write_text("")
    bad = {
        ("--memory-limit", "12 parsecs"): "allowed: a number with KB",
        ("--memory-limit", "150%"): "out of range",
        ("--memory-limit", "0GB"): "out of range",
        ("--temp-directory", str(a_file)): "a file, not a folder",
        ("--temp-directory", str(tmp_path / "no" / "such")): "is not a folder",
    }
    for command in ("sql", "shell"):  # in this process, but one through the command line
        for flag, reason in bad.items():
            args = [command, "--lake", str(smoke_lake), *flag, *(["select 1"] * (command == "sql"))]
            with pytest.raises(SystemExit) as exit:
                lake_main(args)
            (line,) = capsys.readouterr().err.strip().splitlines()
            assert exit.value.code == 2 and flag[0] in line and reason in line, line
    result = run_cli("lake", "shell", "--lake", str(smoke_lake), *flag, check=False)
    assert result.returncode == 2 and result.stdout == "", result
    assert result.stderr.strip().splitlines() == [line]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]


def test_a_query_beyond_the_memory_limit_spills_to_the_temp_directory_and_leaves_nothing(
    smoke_lake: Path, tmp_path: Path
) -> None:
    """Ranking the 4.4 million rows of a self-join under a 100 MB limit: DuckDB writes to the
    temporary folder while it sorts, ranks them 1 to n, and removes the folder it made."""
    from lake.catalog import connect

    query = (
        "select count(*), sum(rank) from (select row_number() over (order by a.speed_mps, "
        "b.gap_m, a.veh, a.t) as rank from steps a join steps b using (episode, t, veh))"
    )
    pairs = "select sum(n * n) from (select count(*) as n from steps group by episode, t, veh)"
    with connect(smoke_lake) as con:
        ((n,),) = con.sql(pairs).fetchall()  # rows of the join: each key's rows, squared
    spill = tmp_path / "spill"
    args = ("lake", "sql", "--lake", str(smoke_lake), "--format", "csv", query)
    proc = _popen(*args, "--memory-limit", "100MB", "--temp-directory", str(spill))
    spilled = set()
    try:
        while proc.poll() is None:
            with contextlib.suppress(OSError):
                spilled.update(p.name for p in spill.iterdir())
            time.sleep(0.002)
        out, err = proc.communicate(timeout=30)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0, err
    assert out.splitlines()[1] == f"{n},{n * (n + 1) // 2}"  # ranks 1 to n
    assert any(name.startswith("duckdb_temp_") for name in spilled), spilled
    assert not spill.exists()


# --- 7. bad profiles -----------------------------------------------------------------------------

BAD_PROFILES = {
    "latin-1": (b'name = "x"\ndescription = "caf\xe9"\nscenarios = ["d25_av50"]\n', "UTF-8"),
    "one section": (
        b'name = "x"\nscenarios = ["d25_av50"]\n[ring]\nsections = 1\n',
        "ring.sections",
    ),
    "largest seed": (b'name = "x"\nscenarios = ["d25_av50"]\nseed = 2147483647\n', "seed = "),
    "episode shorter than loading": (
        b'name = "x"\nscenarios = ["d25_av50"]\n[sim]\nsim_s = 50.0\n',
        "sim.loading_s",
    ),
    "training shorter than loading": (
        b'name = "x"\nscenarios = ["d25_av50"]\n[train]\nsim_s = 50.0\n',
        "train.sim_s",
    ),
    "shorter than one step": (
        b'name = "x"\nscenarios = ["d25_av50"]\n[sim]\nsim_s = 1.0\nstep_s = 2.0\n'
        b"loading_s = 0.0\n",
        "sim.sim_s",
    ),
}


@pytest.mark.parametrize("case", [*BAD_PROFILES, "a directory"])
def test_a_bad_profile_is_one_line_naming_the_key_exit_2_and_nothing_written(
    tmp_path: Path, case: str
) -> None:
    profile = tmp_path / "profiles" / "bad.toml"
    if case == "a directory":
        profile.mkdir(parents=True)
        key = "a directory"
    else:
        profile.parent.mkdir()
        text, key = BAD_PROFILES[case]
        profile.write_bytes(text)
    lake = tmp_path / "lake"
    result = run_cli(
        "ringlake", "collect", "--profile", str(profile), "--lake", str(lake), check=False
    )
    assert result.returncode == 2, result.stderr
    (line,) = result.stderr.strip().splitlines()
    assert key in line and ("must be" in line or "allowed" in line), line
    assert not lake.exists()


def test_the_largest_seed_keeps_every_episode_seed_in_sumos_range() -> None:
    from collect.profile import MAX_SEED, SUMO_MAX_SEED, Profile
    from collect.seeds import eval_seed

    profile = Profile(name="x", scenarios=("d25_av50",), seed=MAX_SEED)
    assert eval_seed(profile, 100_000 - 1) <= SUMO_MAX_SEED


# --- 8. a refused collection changes nothing -----------------------------------------------------


def test_a_refused_collection_leaves_every_file_as_it_was(lake_copy: Path) -> None:
    from lake.lock import RunLock

    args = ("ringlake", "collect", "--profile", "smoke", "--lake", str(lake_copy))
    with RunLock(lake_copy, "smoke"):
        before = _tree(lake_copy)
        held = run_cli(*args, check=False)
        assert held.returncode == 1 and "is being written by pid" in held.stderr, held.stderr
        assert _tree(lake_copy) == before
    before = _tree(lake_copy)
    other_profile = ("--profile", "demo", "--run", "smoke")  # the run was collected with smoke
    for refused in (("--workers", "0"), ("--phases", "nosuch"), other_profile):
        result = run_cli(*args, *refused, check=False)
        assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, refused
        assert _tree(lake_copy) == before, refused


# --- 12. the end line counts what was committed --------------------------------------------------


def test_the_end_line_counts_the_episodes_a_failed_training_committed(
    smoke_lake: Path, tmp_path: Path
) -> None:
    """The training's last checkpoint cannot be written (a folder is in the place of its
    SHA-256): the job fails after committing its first two episodes, and the end line says two
    were written."""
    lake = tmp_path / "lake"
    blocker = lake / "checkpoints/run=smoke/scenario=d25_av50/episode-00003.pt.sha256"
    blocker.mkdir(parents=True)
    args = ("collect", "run", "--profile", "smoke", "--lake", str(lake), "--workers", "1")
    args += ("--phases", "train", "--scenarios", "d25_av50")
    failed = run_cli(*args, check=False)
    assert failed.returncode == 1 and "failed: train d25_av50" in failed.stderr, failed.stderr
    assert "done: 2 episode(s) written, 0 already committed" in failed.stdout, failed.stdout
    blocker.rmdir()
    resumed = run_cli(*args)
    assert "done: 1 episode(s) written, 2 already committed" in resumed.stdout, resumed.stdout
    assert _hashes(lake, ("train",)) == [
        h for h in _hashes(smoke_lake, ("train",)) if h[1] == "d25_av50"
    ]


# --- 9. a catalog connection after a rebuild -----------------------------------------------------


def test_a_second_connection_after_a_rebuild_sees_the_new_catalog(tmp_path: Path) -> None:
    """DuckDB shares one open database per path in a process: `connect` attaches the file to
    a database of its own, so a connection opened after a rebuild sees it, while the first
    keeps its snapshot."""
    import pyarrow as pa
    from test_lake_faults import ONE_RECORD, ONE_ROW, ONE_VEHICLE

    from lake.catalog import build_catalog, connect
    from lake.schema import STEPS, VEHICLES
    from lake.writer import EpisodeWriter, write_run

    lake = tmp_path / "lake"
    write_run(lake, "r", {})

    def add(e: int) -> None:
        writer = EpisodeWriter(lake, "r", "baseline", "s", e)
        writer.write_steps(pa.RecordBatch.from_pylist([ONE_ROW | {"episode": e}], schema=STEPS))
        vehicles = pa.Table.from_pylist([ONE_VEHICLE | {"episode": e}], schema=VEHICLES)
        writer.commit(vehicles, ONE_RECORD)

    add(0)
    build_catalog(lake)
    with connect(lake) as first:
        count = "select count(*) from episodes"
        assert first.sql(count).fetchall() == [(1,)]
        add(1)
        build_catalog(lake)
        with connect(lake) as second:
            assert second.sql(count).fetchall() == [(2,)]
            assert first.sql(count).fetchall() == [(1,)]  # its snapshot, as before
