"""A query's answer in the format a pipeline wants: a box table for people, or CSV, JSON or
Parquet for other tools, on stdout or into a file (`ringlake sql --format`, `ringlake compare`).

CSV is RFC 4180's: a header row, fields separated by commas, a field quoted (with `"` doubled
inside it) only when it holds a comma, a quote or a line break, lines ending in CRLF, nulls as
empty fields. JSON is one array of objects, one per row, in column order; nulls and non-finite
numbers are `null`. Parquet goes to a file only (`--output`). A file is written whole or not at
all: through a temporary file beside it, renamed into place.
"""

from __future__ import annotations

import csv
import datetime
import decimal
import io
import json
import math
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import duckdb
import pyarrow as pa
import pyarrow.parquet as pq

FORMATS = ("table", "csv", "json", "parquet")


class ExportError(ValueError):
    """Output that cannot be produced as asked; the message is one line."""


def check_output(fmt: str, output: str | None) -> Path | None:
    """The output path, checked before any query runs: parquet needs a file, and the file's
    folder must exist."""
    if fmt not in FORMATS:
        raise ExportError(f"--format {fmt!r}: must be one of {', '.join(FORMATS)}")
    if output is None:
        if fmt == "parquet":
            raise ExportError("--format parquet: needs --output FILE (Parquet is binary)")
        return None
    path = Path(output)
    if path.is_dir():
        raise ExportError(f"--output {output}: a folder, not a file")
    if not path.parent.is_dir():
        raise ExportError(f"--output {output}: folder {path.parent} does not exist")
    return path


def _plain(value: Any) -> Any:
    """A value as JSON holds it: non-finite floats as null, dates as ISO 8601, decimals as
    floats, bytes as hex."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, datetime.date | datetime.datetime | datetime.time):
        return value.isoformat()
    if isinstance(value, decimal.Decimal):
        return float(value)
    if isinstance(value, bytes):
        return value.hex()
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def _csv_field(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    if isinstance(value, dict | list):
        return json.dumps(_plain(value))
    return value


def to_csv(table: pa.Table) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\r\n")  # RFC 4180: minimal quoting, CRLF
    writer.writerow(table.column_names)
    for row in table.to_pylist():
        writer.writerow([_csv_field(v) for v in row.values()])
    return out.getvalue()


def to_json(table: pa.Table) -> str:
    rows = [{k: _plain(v) for k, v in row.items()} for row in table.to_pylist()]
    return json.dumps(rows, indent=None, ensure_ascii=False, allow_nan=False) + "\n"


def _shown(con: duckdb.DuckDBPyConnection, table: pa.Table, max_rows: int) -> str:
    """DuckDB's box table of `table`, at most `max_rows` rows shown."""
    buffer = io.StringIO()
    stdout, sys.stdout = sys.stdout, buffer
    try:
        con.from_arrow(table).show(max_rows=max_rows, max_width=200)
    finally:
        sys.stdout = stdout
    return buffer.getvalue()


def _publish(path: Path, write: Any) -> None:
    """Write `path` whole or not at all: a temporary file beside it, then a rename."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # as an ordinary new file, not mkstemp's 0600
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def emit(table: pa.Table, fmt: str, output: Path | None, max_rows: int = 40) -> None:
    """`table` in `fmt` on stdout, or into `output` (every row; `max_rows` limits the box
    table only)."""
    if fmt == "parquet":
        _publish(output, lambda tmp: pq.write_table(table, tmp, compression="zstd"))
        return
    if fmt == "table":
        with duckdb.connect() as con:
            text = _shown(con, table, max_rows)
    else:
        text = to_csv(table) if fmt == "csv" else to_json(table)
    if output is None:
        sys.stdout.write(text)
        sys.stdout.flush()
        return
    _publish(output, lambda tmp: Path(tmp).write_text(text, newline=""))
