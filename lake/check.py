"""`lake check`: every file readable and of the contract's schema, every episode complete."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow.parquet as pq

from lake.schema import SCHEMAS, TABLES
from lake.writer import TEMP_SUFFIX, steps_sha256

_EPISODE_PATH = re.compile(r"run=([^/]+)/phase=([^/]+)/scenario=([^/]+)/episode-(\d{5})\.parquet$")


@dataclass
class CheckReport:
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    episodes: int = 0
    rows: int = 0

    @property
    def ok(self) -> bool:
        return not self.problems


def _key(lake: Path, path: Path) -> tuple[str, str, str, int] | None:
    m = _EPISODE_PATH.search(path.relative_to(lake).as_posix())
    return (m[1], m[2], m[3], int(m[4])) if m else None


def check_lake(lake: Path, hashes: bool = False) -> CheckReport:
    """Inspect the lake; `hashes` also recomputes each steps file's hash against its record."""
    lake = Path(lake)
    report = CheckReport()
    files: dict[str, dict[tuple, Path]] = {t: {} for t in TABLES}
    for table in TABLES:
        for path in sorted((lake / table).glob("**/*")):
            if not path.is_file():
                continue
            rel = path.relative_to(lake)
            if path.name.endswith(TEMP_SUFFIX):
                report.notes.append(f"{rel}: unfinished temporary file (invisible to readers)")
                continue
            key = _key(lake, path)
            if key is None:
                report.problems.append(f"{rel}: not a file of the lake's layout")
                continue
            try:
                schema = pq.read_schema(path)
            except Exception as e:  # any unreadable file is a problem to name, whatever the error
                report.problems.append(f"{rel}: unreadable Parquet ({e})")
                continue
            if not schema.equals(SCHEMAS[table]):
                report.problems.append(f"{rel}: schema differs from the {table} contract")
                continue
            files[table][key] = path

    for key, path in files["episodes"].items():
        rel = path.relative_to(lake)
        record = pq.read_table(path).to_pylist()
        if len(record) != 1 or record[0]["episode"] != key[3]:
            report.problems.append(f"{rel}: must hold one record of episode {key[3]}")
            continue
        record = record[0]
        steps = files["steps"].get(key)
        if steps is None:
            report.problems.append(f"{rel}: committed, but its steps file is missing")
            continue
        if key not in files["vehicles"]:
            report.problems.append(f"{rel}: committed, but its vehicles file is missing")
        rows = pq.ParquetFile(steps).metadata.num_rows
        if rows != record["rows"]:
            report.problems.append(
                f"{steps.relative_to(lake)}: {rows} rows, its commit record says {record['rows']}"
            )
        elif hashes and steps_sha256([pq.read_table(steps)]) != record["steps_sha256"]:
            report.problems.append(
                f"{steps.relative_to(lake)}: content differs from its steps_sha256"
            )
        report.episodes += 1
        report.rows += rows
    for table in ("steps", "vehicles"):
        for key, path in files[table].items():
            if key not in files["episodes"]:
                report.problems.append(
                    f"{path.relative_to(lake)}: no commit record in episodes/ (an interrupted "
                    "episode; invisible to readers, rerun the collection to redo it)"
                )
    runs = {k[0] for t in TABLES for k in files[t]}
    for run in sorted(runs):
        if not (lake / "runs" / f"run={run}" / "run.json").exists():
            report.problems.append(f"runs/run={run}/run.json: missing for run {run!r}")
    return report
