"""The lake's three tables as Delta tables (delta-rs): create, commit files, read snapshots.

Files are written by our own pyarrow writer (lake.writer) and then committed here, one add per
commit, with an application transaction `(run/phase/scenario, episode)`: delta-rs fails the
later of two concurrent commits with the same application id (CommitFailedError), and the retry
re-reads the table, so two writers of the same episode cannot both commit its episodes record.
Each commit also records the file's SHA-256 in its commit info (`ringlake.sha256`), which
`lake check` verifies.
"""

from __future__ import annotations

import json
import os
import random
import socket
import time
import urllib.parse
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
from deltalake import DeltaTable
from deltalake.exceptions import CommitFailedError, DeltaError
from deltalake.schema import Schema as DeltaSchema
from deltalake.transaction import (
    AddAction,
    CommitProperties,
    PostCommitHookProperties,
    RemoveAction,
    Transaction,
    create_table_with_add_actions,
)

from lake.layout import (
    COMMIT_TABLE,
    DELTA_LOG,
    PARTITION_KEYS,
    DataFile,
    delta_log_dir,
    parse_data_file,
    partition_values,
    table_dir,
)
from lake.schema import SCHEMAS

MAX_COMMIT_ATTEMPTS = 50  # conflicts come from other episodes of the same scenario: retry
# The log keeps every commit (no expiry), so every version stays readable and every file ever
# named can be told from one no commit names.
TABLE_CONFIGURATION = {"delta.enableExpiredLogCleanup": "false"}
_HOOKS = PostCommitHookProperties(create_checkpoint=True, cleanup_expired_logs=False)


def table_schema(table: str) -> pa.Schema:
    """The Delta schema of a table as Arrow: the file's columns (dictionaries as their values'
    type, as Delta has no dictionary type) and the partition keys."""
    fields = [
        pa.field(f.name, f.type.value_type, f.nullable) if pa.types.is_dictionary(f.type) else f
        for f in SCHEMAS[table]
    ]
    return pa.schema(fields + [pa.field(k, pa.string(), nullable=False) for k in PARTITION_KEYS])


_DELTA_SCHEMAS = {t: DeltaSchema.from_arrow(table_schema(t)) for t in SCHEMAS}
_ARROW_SCHEMAS = {t: table_schema(t) for t in SCHEMAS}
_OPEN: dict[tuple[str, str], DeltaTable] = {}


def writer_id() -> str:
    return f"pid {os.getpid()} on {socket.gethostname()}"


def table_uri(lake: Path, table: str) -> str:
    """The table's `file://` URI, percent-encoded: delta-rs reads a plain path as a URI, so a
    lake whose path holds a space, `#`, `%` or non-ASCII characters is named by its URI."""
    return table_dir(lake, table).resolve().as_uri()


def exists(lake: Path, table: str) -> bool:
    if (str(table_dir(lake, table).resolve()), table) in _OPEN:
        return True  # opened by this process: tables are never deleted
    return delta_log_dir(lake, table).is_dir() and DeltaTable.is_deltatable(table_uri(lake, table))


def ensure_table(lake: Path, table: str) -> None:
    """Create the table (an empty version 0) unless it exists; safe against a concurrent one."""
    if exists(lake, table):
        return
    root = table_dir(lake, table)
    root.mkdir(parents=True, exist_ok=True)
    try:
        create_table_with_add_actions(
            table_uri(lake, table),
            _DELTA_SCHEMAS[table],
            [],
            mode="ignore",
            partition_by=list(PARTITION_KEYS),
            name=table,
            configuration=TABLE_CONFIGURATION,
        )
    except DeltaError:
        if not exists(lake, table):  # not another creator winning the race: a real failure
            raise


def open_table(lake: Path, table: str, version: int | None = None) -> DeltaTable:
    """The table at `version` (else its latest version); latest ones are cached per process."""
    uri = table_uri(lake, table)
    key = (str(table_dir(lake, table).resolve()), table)
    try:
        if version is not None:
            return DeltaTable(uri, version=version)
        dt = _OPEN.get(key)
        if dt is None:
            dt = _OPEN[key] = DeltaTable(uri)
        else:
            dt.update_incremental()
        return dt
    except (DeltaError, OSError) as e:
        _OPEN.pop(key, None)
        raise diagnose(lake, table, e) from None


def diagnose(lake: Path, table: str, error: BaseException) -> LogError:
    """What in the table's log made delta-rs fail, as one line naming the table and the file:
    a commit that does not parse, a checkpoint `_last_checkpoint` names that is missing or
    unreadable, else delta-rs' own first line."""
    try:
        read_log(lake, table)
    except LogError as found:
        return found
    folder = delta_log_dir(lake, table)
    last = folder / "_last_checkpoint"
    if last.exists():
        try:
            version = int(json.loads(last.read_text())["version"])
        except (ValueError, KeyError, TypeError, UnicodeDecodeError):
            return LogError(f"{table}/{DELTA_LOG}/_last_checkpoint: unreadable")
        checkpoint = folder / f"{version:020d}.checkpoint.parquet"
        if not checkpoint.exists():
            return LogError(
                f"{table}/{DELTA_LOG}/{checkpoint.name}: missing (named by _last_checkpoint)"
            )
        try:
            pq.read_metadata(checkpoint)
        except Exception as e:  # noqa: BLE001 - whatever pyarrow says, the file is damaged
            return LogError(f"{table}/{DELTA_LOG}/{checkpoint.name}: unreadable checkpoint ({e})")
    reason = (str(error).strip().splitlines() or [type(error).__name__])[0]
    return LogError(f"{table}/{DELTA_LOG}: the Delta log does not load ({reason})")


def files(dt: DeltaTable) -> list[DataFile]:
    """The data files of a table version (paths that are not of the lake's layout are skipped:
    `lake check` names them)."""
    actions = pa.table(dt.get_add_actions(flatten=False))
    parsed = (parse_data_file(urllib.parse.unquote(p)) for p in actions.column("path").to_pylist())
    return [f for f in parsed if f is not None]


def committed_files(lake: Path, table: str) -> list[DataFile]:
    return files(open_table(lake, table)) if exists(lake, table) else []


def _local_path(uri: str) -> str:
    """The local path of a delta-rs `file://` URI (or of a plain path), percent-decoded."""
    if uri.startswith("file://"):
        return urllib.parse.unquote(uri.removeprefix("file://"))
    return uri


def partition_files(dt: DeltaTable, run: str, phase: str, scenario: str) -> list[DataFile]:
    filters = [(k, "=", v) for k, v in partition_values(run, phase, scenario).items()]
    # delta-rs percent-encodes the table's URI and its files' (a lake at "my lake" is
    # file:///.../my%20lake): both are decoded before they are compared
    root = Path(_local_path(dt.table_uri))
    found = []
    for uri in dt.file_uris(file_pruning_predicate=filters):
        rel = Path(_local_path(uri)).relative_to(root)
        f = parse_data_file(rel.as_posix())
        if f is not None:
            found.append(f)
    return found


def _stats(path: Path) -> str:
    """Delta file statistics: the row count and the episode's range (for file skipping)."""
    meta = pq.ParquetFile(path).metadata
    stats: dict[str, Any] = {"numRecords": meta.num_rows}
    if meta.num_rows:
        stats |= {"minValues": {}, "maxValues": {}, "nullCount": {"episode": 0}}
        column = meta.schema.to_arrow_schema().get_field_index("episode")
        lows = [meta.row_group(i).column(column).statistics for i in range(meta.num_row_groups)]
        if all(s is not None and s.has_min_max for s in lows):
            stats["minValues"]["episode"] = min(s.min for s in lows)
            stats["maxValues"]["episode"] = max(s.max for s in lows)
    return json.dumps(stats)


def _now_ms() -> int:
    return int(time.time() * 1000)


@dataclass(frozen=True)
class Outcome:
    committed: bool  # False: another writer's file of the same episode is committed


def record_of(lake: Path, key: tuple[str, str, str, int]) -> DataFile | None:
    """The committed episodes record of an episode, or None."""
    if not exists(lake, COMMIT_TABLE):
        return None
    run, phase, scenario, episode = key
    dt = open_table(lake, COMMIT_TABLE)
    found = [f for f in partition_files(dt, run, phase, scenario) if f.episode == episode]
    return found[0] if found else None


def commit_file(lake: Path, table: str, f: DataFile, sha256: str, exclusive: bool) -> Outcome:
    """Commit `f` (already complete on disk) to `table`.

    `exclusive` (the episodes record, the commit point): exactly once per episode; returns
    `Outcome(False)`, committing nothing, if the table already holds another writer's file of
    the same episode. Otherwise (steps, vehicles) the file is added beside any other writer's:
    the record decides which one the episode is. Commits of other episodes of the same scenario
    that race this one are retried.
    """
    ensure_table(lake, table)
    path = f.path(lake, table)
    st = path.stat()
    add = AddAction(
        f.rel, st.st_size, partition_values(f.run, f.phase, f.scenario),
        int(st.st_mtime * 1000), True, _stats(path),
    )  # fmt: skip
    app_id = f"{f.run}/{f.phase}/{f.scenario}"
    meta = {"ringlake": {"file": f.rel, "sha256": sha256, "writer": writer_id()}}
    for attempt in range(MAX_COMMIT_ATTEMPTS):
        dt = open_table(lake, table)
        same = [g for g in partition_files(dt, f.run, f.phase, f.scenario) if g.key == f.key]
        if any(g.token == f.token for g in same):
            return Outcome(True)  # an earlier attempt of this writer went through
        if exclusive and same:
            return Outcome(False)
        try:
            dt.create_write_transaction(
                [add], "append", _ARROW_SCHEMAS[table], partition_by=list(PARTITION_KEYS),
                commit_properties=CommitProperties(
                    custom_metadata=meta, app_transactions=[Transaction(app_id, f.episode)]
                ),
                post_commithook_properties=_HOOKS,
            )  # fmt: skip
            return Outcome(True)
        except CommitFailedError:
            # a concurrent commit of this scenario won the version: re-read and try again
            time.sleep(random.uniform(0.001, 0.01 * (attempt + 1)))
    raise CommitFailedError(f"{table}: {f.rel}: no commit after {MAX_COMMIT_ATTEMPTS} attempts")


def others_of(lake: Path, table: str, f: DataFile) -> list[DataFile]:
    """Other writers' committed files of `f`'s episode in `table`."""
    if not exists(lake, table):
        return []
    dt = open_table(lake, table)
    return [
        g
        for g in partition_files(dt, f.run, f.phase, f.scenario)
        if g.key == f.key and g.token != f.token
    ]


def remove_files(lake: Path, table: str, found: list[DataFile], reason: str) -> None:
    """Commit the removal of `found` from the table (the files stay: older versions name them)."""
    if not found:
        return
    for attempt in range(MAX_COMMIT_ATTEMPTS):
        dt = open_table(lake, table)
        active = {g.rel for g in files(dt)}
        gone = [
            RemoveAction(f.rel, True, _now_ms(), None, partition_values(f.run, f.phase, f.scenario))
            for f in found
            if f.rel in active
        ]
        if not gone:
            return
        meta = {"ringlake": {"removed": [r.path for r in gone], "reason": reason}}
        try:
            dt.create_write_transaction(
                gone, "append", _ARROW_SCHEMAS[table], partition_by=list(PARTITION_KEYS),
                commit_properties=CommitProperties(custom_metadata=meta),
                post_commithook_properties=_HOOKS,
            )  # fmt: skip
            return
        except CommitFailedError:
            time.sleep(random.uniform(0.001, 0.01 * (attempt + 1)))
    raise CommitFailedError(f"{table}: removal: no commit after {MAX_COMMIT_ATTEMPTS} attempts")


@dataclass
class LogEntry:
    version: int
    adds: list[tuple[str, int]]  # (path relative to the table root, size in bytes)
    removes: list[str]
    sha256: dict[str, str]  # path -> SHA-256 recorded by our commit


class LogError(ValueError):
    """A Delta log file that cannot be read (names the file)."""


def read_log(lake: Path, table: str) -> list[LogEntry]:
    """Every commit of the table's log, in version order (a damaged commit file: LogError)."""
    entries = []
    folder = delta_log_dir(lake, table)
    for path in sorted(folder.glob("*.json")):
        if not path.stem.isdigit():
            continue
        entry = LogEntry(int(path.stem), [], [], {})
        try:
            for line in path.read_text().splitlines():
                if not line.strip():
                    continue
                action = json.loads(line)
                if "add" in action:
                    add = action["add"]
                    entry.adds.append((urllib.parse.unquote(add["path"]), int(add["size"])))
                elif "remove" in action:
                    entry.removes.append(urllib.parse.unquote(action["remove"]["path"]))
                elif "commitInfo" in action:
                    ours = action["commitInfo"].get("ringlake") or {}
                    if "sha256" in ours:
                        entry.sha256[ours["file"]] = ours["sha256"]
        except (ValueError, KeyError, TypeError, UnicodeDecodeError) as e:
            raise LogError(f"{table}/{DELTA_LOG}/{path.name}: unreadable commit ({e})") from None
        entries.append(entry)
    return entries


def named_paths(lake: Path, table: str) -> set[str]:
    """Every file path any commit of the table ever added (relative to the table root)."""
    return {p for e in read_log(lake, table) for p, _ in e.adds}
