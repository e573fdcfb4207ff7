"""Atomic per-episode writes.

An episode's steps are streamed, one row group per record batch, into a temporary file whose
name ends in `.inprogress` (no reader's `*.parquet` glob matches it), then published by rename
once the episode ends; its vehicles file follows, and the `episodes` record is written last.
An episode is visible (and counts as done) only once that record exists.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from lake.schema import CLASSES, EPISODES, STEPS, VEHICLES, episode_file

TEMP_SUFFIX = ".inprogress"

# Floats compress best split into byte streams; small ints and repeated keys as dictionaries.
_FLOAT_COLUMNS = ("pos_m", "x_m", "y_m", "speed_mps", "gap_m", "reward")
_DICT_COLUMNS = ("episode", "t", "cls", "lane", "tau_s", "lane_change", "action")


def parquet_options(schema: pa.Schema, compression_level: int) -> dict[str, Any]:
    """Options for `pq.ParquetWriter`: zstd, dictionaries for keys, byte-stream-split floats."""
    names = set(schema.names)
    return {
        "compression": "zstd",
        "compression_level": compression_level,
        "use_dictionary": [c for c in _DICT_COLUMNS if c in names],
        "column_encoding": {c: "BYTE_STREAM_SPLIT" for c in _FLOAT_COLUMNS if c in names}
        | {c: "DELTA_BINARY_PACKED" for c in ("veh", "leader") if c in names},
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
                values = column.fill_null(0).to_numpy(zero_copy_only=False).astype(dtype)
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


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _publish(temp: Path, final: Path) -> None:
    """Make `temp` durable, rename it into place (atomic on POSIX), make the rename durable."""
    with open(temp, "rb") as f:
        os.fsync(f.fileno())
    os.replace(temp, final)
    _fsync_dir(final.parent)


def write_table_atomic(table: pa.Table, final: Path, compression_level: int = 3) -> None:
    """Write a whole (small) table to `final` through a temporary file and a rename."""
    final.parent.mkdir(parents=True, exist_ok=True)
    temp = final.with_name(final.name + TEMP_SUFFIX)
    pq.write_table(table, temp, **parquet_options(table.schema, compression_level))
    _publish(temp, final)


def is_committed(lake: Path, run: str, phase: str, scenario: str, episode: int) -> bool:
    return episode_file(lake, "episodes", run, phase, scenario, episode).exists()


class EpisodeWriter:
    """Streams one episode's steps and commits the episode atomically.

    Use as a context manager: leaving the block by an exception removes the temporary file, and
    nothing of the episode becomes visible.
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
        self._level = compression_level
        self._final = episode_file(self.lake, "steps", run, phase, scenario, episode)
        self._temp = self._final.with_name(self._final.name + TEMP_SUFFIX)
        self._final.parent.mkdir(parents=True, exist_ok=True)
        # A previous attempt may have died after publishing its steps but before its commit record.
        self._final.unlink(missing_ok=True)
        self._writer = pq.ParquetWriter(self._temp, STEPS, **parquet_options(STEPS, self._level))
        self._hasher = StepsHasher()
        self.rows = 0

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

    def commit(self, vehicles: pa.Table, record: dict[str, Any]) -> Path:
        """Publish steps, then vehicles, then the `episodes` record (last: it makes it visible)."""
        self._writer.close()
        _publish(self._temp, self._final)
        write_table_atomic(
            vehicles.cast(VEHICLES),
            episode_file(self.lake, "vehicles", self.run, self.phase, self.scenario, self.episode),
            self._level,
        )
        record = record | {
            "episode": self.episode,
            "rows": self.rows,
            "steps_sha256": self.steps_sha256,
        }
        final = episode_file(
            self.lake, "episodes", self.run, self.phase, self.scenario, self.episode
        )
        write_table_atomic(pa.Table.from_pylist([record], schema=EPISODES), final, self._level)
        return final

    def abort(self) -> None:
        self._writer.close()
        self._temp.unlink(missing_ok=True)


def code_version() -> str:
    """The git commit of the code that wrote the lake, or "unknown" outside a checkout."""
    head = Path(__file__).resolve().parent.parent / ".git"
    try:
        ref = (head / "HEAD").read_text().strip()
        if ref.startswith("ref: "):
            ref_path = head / ref[5:]
            if ref_path.exists():
                return ref_path.read_text().strip()
            packed = (head / "packed-refs").read_text().splitlines()
            return next(line.split()[0] for line in packed if line.endswith(ref[5:]))
        return ref
    except (OSError, StopIteration):
        return "unknown"


def run_json_path(lake: Path, run: str) -> Path:
    return Path(lake) / "runs" / f"run={run}" / "run.json"


def write_run(
    lake: Path, run: str, profile: dict[str, Any], files: dict[str, Path] | None = None
) -> dict[str, Any]:
    """Record the run (profile snapshot, code version, creation time), or return the existing one.

    `files` are copied beside `run.json` under the given names (the network the run drives on),
    each published by rename. A run is resumable only with the profile it was started with;
    raises ValueError otherwise.
    """
    path = run_json_path(lake, run)
    path.parent.mkdir(parents=True, exist_ok=True)
    for name, source in (files or {}).items():
        target = path.parent / name
        if not target.exists():
            temp = target.with_name(target.name + TEMP_SUFFIX)
            temp.write_bytes(Path(source).read_bytes())
            _publish(temp, target)
    profile = json.loads(json.dumps(profile))  # as it reads back: tuples become lists
    if path.exists():
        existing = json.loads(path.read_text())
        if existing["profile"] != profile:
            raise ValueError(
                f"run {run!r} in {lake} was collected with a different profile; "
                "pass another --run NAME or use a new lake"
            )
        return existing
    record = {
        "run": run,
        "profile": profile,
        "code_version": code_version(),
        "created_at": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    temp = path.with_name(path.name + TEMP_SUFFIX)
    temp.write_text(json.dumps(record, indent=2, sort_keys=True))
    _publish(temp, path)
    return record


def retract_episode(lake: Path, run: str, phase: str, scenario: str, episode: int) -> bool:
    """Withdraw a committed episode: its record goes first (the episode vanishes at once), then
    its files. Used when a resumed training redoes episodes its checkpoint does not include."""
    record = episode_file(lake, "episodes", run, phase, scenario, episode)
    if not record.exists():
        return False
    record.unlink()
    _fsync_dir(record.parent)
    for table in ("steps", "vehicles"):
        episode_file(lake, table, run, phase, scenario, episode).unlink(missing_ok=True)
    return True
