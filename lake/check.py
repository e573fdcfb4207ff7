"""`lake check`: the Delta logs and every file they name, and every episode complete.

Always: each table's log reads commit by commit; every file any commit added exists, has the
size its add says and the SHA-256 its commit recorded (a flipped byte anywhere is found); the
files of each table's latest version have a readable footer and the contract's schema; each
committed episodes record holds one row of its episode, and its steps and vehicles files (same
writer token) are committed, the steps with the rows the record says. With `hashes`, every page
of those files is read with its CRC checked and each steps file's content is hashed against
the record's `steps_sha256`. Files that no commit names (a dead writer's, or written by hand)
are notes: no reader sees them. Every damaged file is one problem line; nothing raises.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pyarrow.parquet as pq

from lake import delta
from lake.layout import (
    COMMIT_TABLE,
    DELTA_LOG,
    TABLES,
    DataFile,
    is_lake,
    is_temp,
    parse_data_file,
    run_json_path,
    table_dir,
)
from lake.schema import SCHEMAS
from lake.writer import file_sha256, steps_sha256


@dataclass
class CheckReport:
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    episodes: int = 0
    rows: int = 0
    lake: bool = True  # False: nothing of a lake at the path
    unread: set[str] = field(default_factory=set)  # tables whose log does not read

    @property
    def ok(self) -> bool:
        return self.lake and not self.problems


def _first_line(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return f"{type(e).__name__}: {text[0]}" if text else type(e).__name__


def _check_table(lake: Path, table: str, report: CheckReport, hashes: bool) -> list[DataFile]:
    """Check one table's log and files; returns the files of its latest version that are
    sound."""
    try:
        log = delta.read_log(lake, table)
    except delta.LogError as e:
        report.problems.append(str(e))
        report.unread.add(table)
        return []
    try:
        current = delta.files(delta.open_table(lake, table))
    except delta.LogError as e:  # names the file (a missing or damaged checkpoint)
        report.problems.append(str(e))
        report.unread.add(table)
        return []
    except Exception as e:  # noqa: BLE001 - any error of delta-rs reading the log is a problem
        report.problems.append(
            f"{table}/{DELTA_LOG}: the Delta table does not load ({_first_line(e)})"
        )
        report.unread.add(table)
        return []
    named: dict[str, int] = {}
    recorded: dict[str, str] = {}
    for entry in log:
        named |= dict(entry.adds)
        recorded |= entry.sha256
    damaged: set[str] = set()
    for rel, size in sorted(named.items()):
        path = table_dir(lake, table) / rel
        name = f"{table}/{rel}"
        if not path.is_file():
            report.problems.append(f"{name}: named by the log, but missing")
        elif path.stat().st_size != size:
            report.problems.append(f"{name}: {path.stat().st_size} bytes, its commit says {size}")
        elif rel in recorded and file_sha256(path) != recorded[rel]:
            report.problems.append(f"{name}: content differs from the SHA-256 of its commit")
        else:
            continue
        damaged.add(rel)
    sound = []
    for f in current:
        if f.rel in damaged:
            continue
        path = f.path(lake, table)
        try:
            schema = pq.read_schema(path)
            if hashes:
                pq.read_table(path, page_checksum_verification=True)
        except Exception as e:  # noqa: BLE001 - whatever the reader says, it names this file
            report.problems.append(f"{table}/{f.rel}: unreadable Parquet ({_first_line(e)})")
            continue
        if not schema.equals(SCHEMAS[table]):
            report.problems.append(f"{table}/{f.rel}: schema differs from the {table} contract")
            continue
        sound.append(f)
    root = table_dir(lake, table)
    for path in sorted(root.glob("run=*/phase=*/scenario=*/*")) if root.is_dir() else []:
        rel = path.relative_to(root).as_posix()
        if is_temp(path):
            report.notes.append(f"{table}/{rel}: unfinished temporary file (invisible to readers)")
        elif rel not in named:
            what = "a writer's uncommitted file" if parse_data_file(rel) else "not of the layout"
            report.notes.append(f"{table}/{rel}: no commit names it ({what}; invisible to readers)")
    return sound


def check_lake(lake: Path, hashes: bool = False) -> CheckReport:
    """Inspect the lake; `hashes` also reads every page and recomputes each steps hash."""
    lake = Path(lake)
    report = CheckReport()
    if not is_lake(lake):
        report.lake = False
        return report
    sound: dict[str, dict[tuple, DataFile]] = {}
    for table in TABLES:
        if not delta.exists(lake, table):
            if (table_dir(lake, table)).exists():
                report.problems.append(
                    f"{table}: a folder without a Delta log (a lake written before its tables "
                    "were Delta tables: collect it again into a new lake)"
                )
            sound[table] = {}
            continue
        sound[table] = {(f.key, f.token): f for f in _check_table(lake, table, report, hashes)}
    committed_keys = set()
    # a log that does not read is the one problem: the records cannot be matched with files
    records = sorted(sound[COMMIT_TABLE].items()) if not report.unread else []
    for (key, token), record_file in records:
        committed_keys.add((key, token))
        name = f"{COMMIT_TABLE}/{record_file.rel}"
        try:
            record = pq.read_table(record_file.path(lake, COMMIT_TABLE)).to_pylist()
        except Exception as e:  # noqa: BLE001
            report.problems.append(f"{name}: unreadable ({_first_line(e)})")
            continue
        if len(record) != 1 or record[0]["episode"] != key[3]:
            report.problems.append(f"{name}: must hold one record of episode {key[3]}")
            continue
        record = record[0]
        steps = sound["steps"].get((key, token))
        if steps is None:
            report.problems.append(f"{name}: committed, but its steps file is not (or damaged)")
            continue
        if (key, token) not in sound["vehicles"]:
            report.problems.append(f"{name}: committed, but its vehicles file is not (or damaged)")
        path = steps.path(lake, "steps")
        rows = pq.ParquetFile(path).metadata.num_rows
        if rows != record["rows"]:
            report.problems.append(
                f"steps/{steps.rel}: {rows} rows, its episodes record says {record['rows']}"
            )
        elif hashes and steps_sha256([pq.read_table(path)]) != record["steps_sha256"]:
            report.problems.append(f"steps/{steps.rel}: content differs from its steps_sha256")
        report.episodes += 1
        report.rows += rows
    for table in ("steps", "vehicles") if not report.unread else ():
        for (key, token), f in sorted(sound[table].items()):
            if (key, token) not in committed_keys:
                report.notes.append(
                    f"{table}/{f.rel}: committed without its episodes record (an interrupted "
                    "episode; invisible in the catalog; the run's next collection withdraws it)"
                )
    runs = {key[0] for t in TABLES for (key, _) in sound[t]}
    for run in sorted(runs):
        if not run_json_path(lake, run).exists():
            report.problems.append(f"{run_json_path(Path('.'), run)}: missing for run {run!r}")
    return report
