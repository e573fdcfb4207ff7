"""Atomic, exactly-once per-episode writes into the lake's Delta tables.

An episode's steps are streamed, one row group per record batch, into a hidden temporary file
unique to the writer; when the episode ends it is fsynced and renamed to its final name (which
carries the writer's token, so no two writers share a path), then the vehicles file and the
episodes record are published the same way. Then the three files are committed to their Delta
tables in the order steps, vehicles, episodes: the episodes commit is the episode's commit
point. An episode exists (for `is_committed`, the catalog and every reader) once its episodes
record is committed; a writer that finds another writer's file of the same episode already
committed removes its own files and raises `AlreadyCommitted`. A writer never deletes a file
it did not create; `prepare_run` (under the run's lock, before a collection starts) clears what
dead writers left: unfinished files, files no commit names, and steps or vehicles committed
without their episodes record.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from lake import delta
from lake.layout import (
    TABLES,
    TEMP_SUFFIX,
    DataFile,
    check_name,
    is_temp,
    network_path,
    new_token,
    parse_data_file,
    run_dir,
    run_json_path,
    run_tables_dir,
    temp_path,
)
from lake.publish import publish, publish_bytes, publish_temp, publish_text
from lake.schema import CLASSES, EPISODES, STEPS, VEHICLES

# Floats compress best split into byte streams; small ints and repeated keys as dictionaries.
_FLOAT_COLUMNS = ("pos_m", "x_m", "y_m", "speed_mps", "gap_m", "reward")
_DICT_COLUMNS = ("episode", "t", "cls", "lane", "tau_s", "lane_change", "action")


class AlreadyCommitted(RuntimeError):
    """Another writer committed this episode first; this writer's files are gone."""


def parquet_options(schema: pa.Schema, compression_level: int) -> dict[str, Any]:
    """Options for `pq.ParquetWriter`: zstd, dictionaries for keys, byte-stream-split floats,
    and a CRC per page (so `lake check --hashes` finds a flipped byte in any page)."""
    names = set(schema.names)
    return {
        "compression": "zstd",
        "compression_level": compression_level,
        "use_dictionary": [c for c in _DICT_COLUMNS if c in names],
        "column_encoding": {c: "BYTE_STREAM_SPLIT" for c in _FLOAT_COLUMNS if c in names}
        | {c: "DELTA_BINARY_PACKED" for c in ("veh", "leader") if c in names},
        "write_page_checksum": True,
    }


class StepsHasher:
    """SHA-256 of an episode's steps content, independent of how the rows are split into batches.

    Each column has its own running hash over canonical bytes (values with nulls as zero, then a
    validity byte per row; `cls` as its code in CLASSES), so the lake's file read back gives the
    same digest as the writer's stream.
    """

    def __init__(self, schema: pa.Schema = STEPS) -> None:
        self._schema = schema
        self._values = [hashlib.sha256() for _ in schema]
        self._valid = [hashlib.sha256() for _ in schema]

    def update(self, batch: pa.RecordBatch | pa.Table) -> None:
        for i, field in enumerate(self._schema):
            column = batch.column(field.name)
            if pa.types.is_dictionary(field.type):
                column = pc.index_in(column.cast(pa.string()), value_set=pa.array(CLASSES))
                values = column.to_numpy(zero_copy_only=False).astype(np.int8)
            else:
                dtype = field.type.to_pandas_dtype()
                zero = pa.scalar(False if pa.types.is_boolean(field.type) else 0, field.type)
                values = column.fill_null(zero).to_numpy(zero_copy_only=False).astype(dtype)
            self._values[i].update(np.ascontiguousarray(values).tobytes())
            if field.nullable:
                valid = column.is_valid().to_numpy(zero_copy_only=False).astype(np.uint8)
                self._valid[i].update(valid.tobytes())

    def hexdigest(self) -> str:
        total = hashlib.sha256()
        for values, valid in zip(self._values, self._valid, strict=True):
            total.update(values.digest())
            total.update(valid.digest())
        return total.hexdigest()


def steps_sha256(batches: Iterable[pa.RecordBatch | pa.Table]) -> str:
    """The steps hash of a sequence of batches (or of a table read back from the lake)."""
    hasher = StepsHasher()
    for batch in batches:
        hasher.update(batch)
    return hasher.hexdigest()


def file_sha256(path: Path) -> str:
    """SHA-256 of a whole file's bytes (recorded in the file's Delta commit)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            h.update(chunk)
    return h.hexdigest()


def write_table_atomic(table: pa.Table, final: Path, compression_level: int = 3) -> None:
    """Write a whole (small) table to `final` through a temporary file and a rename."""
    options = parquet_options(table.schema, compression_level)
    publish(final, lambda temp: pq.write_table(table, temp, **options))


def _episode_file(lake: Path, table: str, run: str, phase: str, scenario: str, episode: int):
    if not delta.exists(lake, table):
        return None
    found = [
        f
        for f in delta.partition_files(delta.open_table(lake, table), run, phase, scenario)
        if f.episode == episode
    ]
    return found[0] if found else None


def is_committed(lake: Path, run: str, phase: str, scenario: str, episode: int) -> bool:
    """True once the episode's episodes record is committed (the episode's commit point)."""
    return _episode_file(lake, "episodes", run, phase, scenario, episode) is not None


def episode_files(lake: Path, run: str, phase: str, scenario: str, episode: int) -> dict[str, Path]:
    """The committed files of an episode, by table ({} if the episode is not committed)."""
    record = _episode_file(lake, "episodes", run, phase, scenario, episode)
    if record is None:
        return {}
    return {t: record.path(lake, t) for t in TABLES}


def episode_file(lake: Path, table: str, run: str, phase: str, scenario: str, episode: int) -> Path:
    """The committed file of an episode in `table`; for an episode not committed, a path that
    does not exist (no writer draws the all-zero token)."""
    found = episode_files(lake, run, phase, scenario, episode)
    if found:
        return found[table]
    return DataFile(run, phase, scenario, episode, "0" * 16).path(lake, table)


def episode_record(lake: Path, run: str, phase: str, scenario: str, episode: int):
    """The committed episodes record of an episode as a dict, or None."""
    found = episode_files(lake, run, phase, scenario, episode)
    return pq.read_table(found["episodes"]).to_pylist()[0] if found else None


def committed_episodes(lake: Path, run: str) -> set[tuple[str, str, str, int]]:
    """(run, phase, scenario, episode) of every committed episode of `run`."""
    return {f.key for f in delta.committed_files(lake, "episodes") if f.run == run}


def committed_rows(lake: Path, run: str, keys: set) -> dict[tuple[str, str, str, int], int]:
    """The steps rows of the committed episodes of `run` among `keys`, from their records."""
    return {
        f.key: pq.read_table(f.path(lake, "episodes"), columns=["rows"])["rows"][0].as_py()
        for f in delta.committed_files(lake, "episodes")
        if f.run == run and f.key in keys
    }


_UNFINISHED: set[EpisodeWriter] = set()  # this process's writers neither committed nor aborted


def abort_unfinished() -> int:
    """Abort every writer of this process that was neither committed nor aborted; how many.

    For a process that is stopping (SIGTERM in a collection's worker): a signal that lands
    after a writer created its steps file but before its owner holds it (inside the
    constructor, or before the owner stores what it returned) leaves that file to no `with`
    and no `except` of the owner's."""
    writers = list(_UNFINISHED)
    for writer in writers:
        writer.abort()
    return len(writers)


class EpisodeWriter:
    """Streams one episode's steps and commits the episode atomically, exactly once.

    Use as a context manager: leaving the block by an exception removes this writer's
    uncommitted files, and nothing of the episode becomes visible.
    """

    def __init__(
        self,
        lake: Path,
        run: str,
        phase: str,
        scenario: str,
        episode: int,
        compression_level: int = 3,
    ) -> None:
        self.lake, self.run, self.phase, self.scenario, self.episode = (
            Path(lake),
            run,
            phase,
            scenario,
            episode,
        )
        for what, name in (("run", run), ("phase", phase), ("scenario", scenario)):
            check_name(what, name)
        self.token = new_token()
        self.file = DataFile(run, phase, scenario, episode, self.token)
        self._level = compression_level
        self._created: list[Path] = []  # this writer's files, deleted unless committed
        self._committed: set[str] = set()  # tables whose current version holds our file
        self._withdrawn: set[str] = set()  # tables that held it: older versions name the file
        final = self.file.path(self.lake, "steps")
        final.parent.mkdir(parents=True, exist_ok=True)
        self._temp = temp_path(final, self.token)
        self._created.append(self._temp)
        self._hasher = StepsHasher()
        self.rows = 0
        self._writer: pq.ParquetWriter | None = None
        _UNFINISHED.add(self)  # before the file exists: `abort_unfinished` then removes it
        self._writer = pq.ParquetWriter(self._temp, STEPS, **parquet_options(STEPS, self._level))

    def __enter__(self) -> EpisodeWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort()

    def write_steps(self, batch: pa.RecordBatch) -> None:
        """Append one record batch (one row group) of steps."""
        self._writer.write_batch(batch)
        self._hasher.update(batch)
        self.rows += batch.num_rows

    @property
    def steps_sha256(self) -> str:
        return self._hasher.hexdigest()

    def _close_writer(self) -> None:
        writer, self._writer = self._writer, None
        if writer is not None:
            writer.close()

    def commit(self, vehicles: pa.Table, record: dict[str, Any]) -> Path:
        """Publish the three files, then commit steps, vehicles and last the episodes record.

        Raises AlreadyCommitted (after removing this writer's files) if another writer
        committed the episode first; any other failure also removes this writer's uncommitted
        files before it propagates.
        """
        try:
            episodes = self._commit(vehicles, record)
        except BaseException as e:
            self._settle()
            if "episodes" not in self._committed and not isinstance(e, AlreadyCommitted):
                try:  # a failure before the commit point: withdraw what went in (best effort;
                    self._withdraw()  # else the run's next collection does it)
                except Exception:  # noqa: BLE001 - the first error is the one to report
                    pass
            self.abort()
            raise
        _UNFINISHED.discard(self)
        return episodes

    def _commit(self, vehicles: pa.Table, record: dict[str, Any]) -> Path:
        self._close_writer()
        steps = self.file.path(self.lake, "steps")
        self._created.append(steps)
        publish_temp(self._temp, steps)
        paths = {"steps": steps}
        record = record | {
            "episode": self.episode,
            "rows": self.rows,
            "steps_sha256": self.steps_sha256,
        }
        tables = {
            "vehicles": vehicles.cast(VEHICLES),
            "episodes": pa.Table.from_pylist([record], schema=EPISODES),
        }
        for name, table in tables.items():
            path = paths[name] = self.file.path(self.lake, name)
            path.parent.mkdir(parents=True, exist_ok=True)
            self._created.append(path)
            write_table_atomic(table, path, self._level)
        if delta.record_of(self.lake, self.file.key) is not None:
            self._lost()  # another writer was first: commit nothing
        for name in ("steps", "vehicles"):
            delta.commit_file(self.lake, name, self.file, file_sha256(paths[name]), False)
            self._committed.add(name)
        episodes = paths["episodes"]
        if not delta.commit_file(
            self.lake, "episodes", self.file, file_sha256(episodes), True
        ).committed:
            self._lost()
        self._committed.add("episodes")
        # the episode is this writer's: withdraw what other writers of it (dead, or about to
        # lose) added to steps and vehicles, so each table holds it once
        for name in ("steps", "vehicles"):
            others = delta.others_of(self.lake, name, self.file)
            delta.remove_files(self.lake, name, others, "another writer committed the episode")
        return episodes

    def _settle(self) -> None:
        """Mark committed what the logs name of this writer's files, whatever this process saw
        returned: a SIGTERM or Ctrl-C can land inside `delta.commit_file` after the commit
        went through and before it returned, and a file a commit names must never be removed
        (the episode would be committed without its record, or a table would name a missing
        file). A log that cannot be read counts as naming the file: an unnamed file left on
        disk is harmless, a named one removed is not."""
        for name in ("steps", "vehicles", "episodes"):
            if name in self._committed | self._withdrawn:
                continue
            try:
                named = self.file.rel in delta.named_paths(self.lake, name)
            except Exception:  # noqa: BLE001 - see above: keep the file
                named = True
            if named:
                self._committed.add(name)

    def _lost(self) -> None:
        """Another writer committed the episode: withdraw this writer's adds and stop."""
        self._withdraw()
        raise AlreadyCommitted(
            f"{self.phase} {self.scenario} episode {self.episode} of run {self.run!r}: "
            "already committed by another writer"
        )

    def _withdraw(self) -> None:
        for name in sorted(self._committed - {"episodes"}):
            delta.remove_files(self.lake, name, [self.file], "its writer lost the episode")
            self._committed.discard(name)
            self._withdrawn.add(name)

    def abort(self) -> None:
        """Remove this writer's files that no commit names (never another writer's, and never
        one a commit named: older versions read it)."""
        try:
            self._close_writer()
        except OSError:
            pass  # a full disk fails the close too; the file goes below all the same
        committed = {self.file.path(self.lake, t) for t in self._committed | self._withdrawn}
        for path in self._created:
            if path not in committed:
                path.unlink(missing_ok=True)
        _UNFINISHED.discard(self)


CHECKOUT = Path(__file__).resolve().parent.parent  # the checkout this code runs from


def code_version(root: Path = CHECKOUT) -> str:
    """The git commit checked out at `root` (this code's checkout by default), or "unknown"
    outside a checkout. In a linked worktree `.git` is a file naming the worktree's own git
    folder, whose `commondir` leads to the shared refs."""
    git = root / ".git"
    try:
        if git.is_file():
            git = root / git.read_text().strip().removeprefix("gitdir:").strip()
        common = (
            git / (git / "commondir").read_text().strip() if (git / "commondir").exists() else git
        )
        ref = (git / "HEAD").read_text().strip()
        if not ref.startswith("ref: "):
            return ref
        name = ref[5:]
        for folder in (git, common):
            if (folder / name).exists():
                return (folder / name).read_text().strip()
        packed = (common / "packed-refs").read_text().splitlines()
        return next(line.split()[0] for line in packed if line.endswith(" " + name))
    except (OSError, StopIteration):
        return "unknown"


def check_resumable(lake: Path, run: str, profile: dict[str, Any]) -> dict[str, Any] | None:
    """The run's record if the run exists with this profile, None if it does not exist yet;
    ValueError if it was collected with another profile. Reads only."""
    path = run_json_path(lake, run)
    if not path.exists():
        return None
    existing = json.loads(path.read_text())
    if existing["profile"] != json.loads(json.dumps(profile)):  # tuples read back as lists
        raise ValueError(
            f"run {run!r} in {lake} was collected with a different profile; "
            "pass another --run NAME or use a new lake"
        )
    return existing


def write_run(
    lake: Path, run: str, profile: dict[str, Any], files: dict[str, bytes] | None = None
) -> dict[str, Any]:
    """Record the run (profile snapshot, code version, creation time), or return the existing one.

    `files` (name: content) are written beside `run.json` (the network the run drives on), each
    published by rename. A run is resumable only with the profile it was started with;
    raises ValueError otherwise.
    """
    path = run_json_path(lake, run)
    existing = check_resumable(lake, run, profile)  # before anything is written
    path.parent.mkdir(parents=True, exist_ok=True)
    for name, content in (files or {}).items():
        publish_bytes(path.parent / name, content, replace=False)
    if existing is not None:
        return existing
    profile = json.loads(json.dumps(profile))  # as it reads back: tuples become lists
    record = {
        "run": run,
        "profile": profile,
        "code_version": code_version(),
        "created_at": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    publish_text(path, json.dumps(record, indent=2, sort_keys=True), replace=False)
    return json.loads(path.read_text())


def retract_episode(lake: Path, run: str, phase: str, scenario: str, episode: int) -> bool:
    """Withdraw a committed episode: its record's removal is committed first (the episode
    vanishes at once), then its steps and vehicles. The files stay, for older versions."""
    record = _episode_file(lake, "episodes", run, phase, scenario, episode)
    if record is None:
        return False
    for table in ("episodes", "steps", "vehicles"):
        found = [
            f
            for f in delta.committed_files(lake, table)
            if f.key == (run, phase, scenario, episode)
        ]
        delta.remove_files(lake, table, found, "retracted")
    return True


@dataclass
class Cleanup:
    removed_files: int = 0  # unfinished files and files no commit names, deleted
    withdrawn: int = 0  # steps or vehicles committed without an episodes record, removed


def prepare_run(lake: Path, run: str) -> Cleanup:
    """Make the run's tables ready to write, and clear what dead writers of the run left.

    Call with the run's lock held (lake.lock), before any writer of the run starts: every file
    of the run that is unfinished or that no commit names is then a dead writer's, and so are
    steps and vehicles files committed without their episodes record.
    """
    lake = Path(lake)
    cleanup = Cleanup()
    for table in TABLES:
        delta.ensure_table(lake, table)
    records = {f.key: f.token for f in delta.committed_files(lake, "episodes") if f.run == run}
    for table in ("steps", "vehicles"):
        orphans = [
            f
            for f in delta.committed_files(lake, table)
            if f.run == run and records.get(f.key) != f.token
        ]
        delta.remove_files(lake, table, orphans, "interrupted before its episodes record")
        cleanup.withdrawn += len(orphans)
    for table in TABLES:
        named = delta.named_paths(lake, table)
        folder = run_tables_dir(lake, table, run)
        for path in sorted(folder.glob("phase=*/scenario=*/*")) if folder.is_dir() else []:
            rel = path.relative_to(folder.parent).as_posix()
            unnamed = parse_data_file(rel) is not None and rel not in named
            if path.is_file() and (is_temp(path) or unnamed):
                path.unlink()
                cleanup.removed_files += 1
    return cleanup


def run_exists(lake: Path, run: str) -> bool:
    return run_json_path(lake, run).exists()


def run_bytes(lake: Path, run: str) -> int:
    """Bytes of the run's committed files, over the three tables."""
    return sum(
        f.path(lake, t).stat().st_size
        for t in TABLES
        for f in delta.committed_files(lake, t)
        if f.run == run
    )


_publish = publish_temp  # the name callers written before lake.publish import

__all__ = [
    "TEMP_SUFFIX",
    "AlreadyCommitted",
    "EpisodeWriter",
    "StepsHasher",
    "episode_file",
    "episode_files",
    "episode_record",
    "is_committed",
    "network_path",
    "prepare_run",
    "retract_episode",
    "run_dir",
    "run_json_path",
    "steps_sha256",
    "write_run",
]
