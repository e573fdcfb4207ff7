"""The DuckDB catalog: `catalog.duckdb` in the lake root, with a view per table.

Views use absolute paths, so the catalog works from any working directory. The `steps` and
`vehicles` views keep only committed episodes (those with an `episodes` record): a file whose
episode died before its commit record is never visible.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Iterable
from pathlib import Path

import duckdb
import pyarrow as pa

from lake.schema import PARTITION_KEYS, SCHEMAS

CATALOG_NAME = "catalog.duckdb"
_HIVE = (
    "hive_partitioning = true, hive_types = {'run': VARCHAR, 'phase': VARCHAR, 'scenario': VARCHAR}"
)


def _duckdb_type(t: pa.DataType) -> str:
    if pa.types.is_dictionary(t) or pa.types.is_string(t):
        return "VARCHAR"
    return {
        pa.int8(): "TINYINT",
        pa.int32(): "INTEGER",
        pa.int64(): "BIGINT",
        pa.float32(): "FLOAT",
        pa.float64(): "DOUBLE",
    }[t]


def _source(lake: Path, table: str) -> str:
    """A relation over a table's files, or an empty relation of the right types if it has none."""
    if any((lake / table).glob("**/*.parquet")):
        glob = (lake / table).as_posix() + "/**/*.parquet"
        return f"read_parquet('{glob}', {_HIVE})"
    columns = [f"cast(null as {_duckdb_type(f.type)}) as {f.name}" for f in SCHEMAS[table]]
    columns += [f"cast(null as VARCHAR) as {k}" for k in PARTITION_KEYS]
    return f"(select {', '.join(columns)} where false)"


def view_sql(lake: Path) -> list[str]:
    lake = Path(lake).resolve()
    keys = ", ".join(PARTITION_KEYS + ("episode",))
    statements = [f"create or replace view episodes as select * from {_source(lake, 'episodes')}"]
    for table in ("steps", "vehicles"):
        statements.append(
            f"create or replace view {table} as select t.* from {_source(lake, table)} as t "
            f"semi join episodes using ({keys})"
        )
    runs = (lake / "runs").as_posix() + "/run=*/run.json"
    if any((lake / "runs").glob("run=*/run.json")):
        statements.append(
            "create or replace view runs as select run, code_version, "
            "cast(created_at as timestamptz) as created_at, profile from read_json("
            f"'{runs}', columns = {{run: 'VARCHAR', code_version: 'VARCHAR', "
            "created_at: 'VARCHAR', profile: 'JSON'}, hive_partitioning = false)"
        )
    else:
        statements.append(
            "create or replace view runs as select cast(null as VARCHAR) as run, "
            "cast(null as VARCHAR) as code_version, cast(null as timestamptz) as created_at, "
            "cast(null as JSON) as profile where false"
        )
    return statements


def build_catalog(lake: Path, extra_sql: Iterable[Path] = ()) -> Path:
    """(Re)write `catalog.duckdb`: the table views, then each of `extra_sql` (macros, views)."""
    lake = Path(lake)
    lake.mkdir(parents=True, exist_ok=True)
    path = lake / CATALOG_NAME
    with duckdb.connect(str(path)) as con:
        for statement in view_sql(lake):
            con.execute(statement)
        for sql_file in extra_sql:
            con.execute(Path(sql_file).read_text())
    return path


def connect(lake: Path, read_only: bool = True) -> duckdb.DuckDBPyConnection:
    """A connection to the lake's catalog (which must exist: `python -m lake catalog`)."""
    path = Path(lake) / CATALOG_NAME
    if not path.exists():
        raise FileNotFoundError(f"{path}: no catalog; run `python -m lake catalog --lake {lake}`")
    return duckdb.connect(str(path), read_only=read_only)


def query_sql_files() -> list[Path]:
    """The `.sql` files of the queries folder, found on disk (lake imports nothing of ours)."""
    spec = importlib.util.find_spec("queries")
    if spec is None or spec.origin is None:
        return []
    return sorted(Path(spec.origin).parent.glob("*.sql"))
