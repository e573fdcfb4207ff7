"""The DuckDB catalog: `catalog.duckdb` in the lake root, pinned to one version of the lake.

Building the catalog reads one version of the episodes table (the latest, or `as_of`): its files
are the committed episodes, and each record's writer token names that episode's steps and
vehicles files. The `steps`, `vehicles` and `episodes` views read exactly those files, listed by
name, so a view never re-lists a folder: a session that keeps the catalog open keeps its
snapshot, whatever is committed, retracted or rebuilt meanwhile (committed files are never
deleted). `lake_snapshot` says which versions the catalog is pinned to, `lake_files` lists the
files of each table's version with whether their episode is committed.

Paths in the views are relative to the lake root, so a moved or copied lake keeps working: a
connection sets DuckDB's `file_search_path` to the lake (`connect` does; from the DuckDB CLI,
`SET file_search_path = '<lake>'` or start it in the lake folder).

`build_catalog` writes the views into a private temporary database, calls `install(con)` if
given (where a consumer adds its relations), then publishes the file atomically; builds may
run concurrently, the last one to finish wins, each complete.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

import duckdb

from lake import delta
from lake.layout import (
    COMMIT_TABLE,
    NETWORK_FILE,
    PARTITION_KEYS,
    TABLES,
    DataFile,
    catalog_path,
    is_lake,
    run_json_glob,
)
from lake.publish import publish
from lake.schema import SCHEMAS, duckdb_type

CATALOG_NAME = catalog_path(Path(".")).name
_HIVE = (
    "hive_partitioning = true, hive_types = {'run': VARCHAR, 'phase': VARCHAR, 'scenario': VARCHAR}"
)


# a query needing more memory than this spills to its temporary directory instead of being
# killed: DuckDB's own default (80% of the memory it sees) leaves too little beside other work
DEFAULT_MEMORY_LIMIT = "50%"  # of the memory DuckDB sees (a cgroup's limit, else the RAM)


def session_temp_directory() -> Path:
    """A spill folder of this process's own, under the system's temporary folder: not yet
    created, so DuckDB creates it on the first spill and removes it, with its files, on close
    (it removes only a folder it created; two sessions never share one)."""
    name = f"ringlake-duckdb-{os.getpid()}-{secrets.token_hex(4)}"
    return Path(tempfile.gettempdir()) / name


class LakeError(ValueError):
    """No lake at the path, or a version it does not have (one line for the user)."""


def _quote(value: str) -> str:
    return "'" + value.replace("'", "''") + "'"


def _empty(table: str) -> str:
    columns = [f"cast(null as {duckdb_type(f.type)}) as {f.name}" for f in SCHEMAS[table]]
    columns += [f"cast(null as VARCHAR) as {k}" for k in PARTITION_KEYS]
    return f"select {', '.join(columns)} where false"


def snapshot(lake: Path, as_of: int | None = None) -> tuple[int | None, list[DataFile]]:
    """(episodes table version, committed episodes' files) at `as_of` or the latest version."""
    lake = Path(lake)
    if not delta.exists(lake, COMMIT_TABLE):
        if as_of is not None:
            raise LakeError(f"{lake}: no episodes table yet, so no version {as_of}")
        return None, []
    latest = delta.open_table(lake, COMMIT_TABLE)
    if as_of is not None and not 0 <= as_of <= latest.version():
        raise LakeError(f"--as-of {as_of}: the episodes table has versions 0 to {latest.version()}")
    dt = latest if as_of is None else delta.open_table(lake, COMMIT_TABLE, as_of)
    records = sorted(delta.files(dt), key=lambda f: (f.key, f.token))
    return dt.version(), records


def view_sql(lake: Path, as_of: int | None = None) -> list[str]:
    """Statements defining the lake's views (and snapshot tables) at one version."""
    lake = Path(lake)
    return views_of(lake, *snapshot(lake, as_of))


def views_of(lake: Path, version: int | None, records: list[DataFile]) -> list[str]:
    """Statements defining the lake's views over the committed episodes' files `records` (all
    of the episodes table's `version`), and snapshot tables."""
    return lake_views(lake, records) + _snapshot_tables(lake, version, records)


def lake_views(lake: Path, records: list[DataFile]) -> list[str]:
    """Statements defining the lake's views over the committed episodes' files `records` (all
    of a version's, or some of them: `lake.growth`), without the snapshot tables (which read
    the other tables' Delta logs)."""
    # the views name files relative to the lake root: the session searches from there
    statements = [f"set file_search_path = {_quote(str(lake.resolve()))}"]
    for table in TABLES:
        if records:
            paths = ", ".join(_quote(f.lake_rel(table)) for f in records)
            body = f"select * from read_parquet([{paths}], {_HIVE})"
        else:
            body = _empty(table)
        statements.append(f"create or replace view {table} as {body}")
    if any((lake / "runs").glob("run=*/run.json")):
        # network_file: absolute in every session, from the lake root the session searches
        statements.append(
            "create or replace view runs as select run, code_version, "
            "cast(created_at as timestamptz) as created_at, profile, "
            "rtrim(current_setting('file_search_path'), '/') || '/runs/run=' || run || "
            f"'/{NETWORK_FILE}' as network_file from read_json("
            f"{_quote(run_json_glob())}, columns = {{run: 'VARCHAR', code_version: 'VARCHAR', "
            "created_at: 'VARCHAR', profile: 'JSON'}, hive_partitioning = false)"
        )
    else:
        statements.append(
            "create or replace view runs as select cast(null as VARCHAR) as run, "
            "cast(null as VARCHAR) as code_version, cast(null as timestamptz) as created_at, "
            "cast(null as JSON) as profile, cast(null as VARCHAR) as network_file where false"
        )
    return statements


def _snapshot_tables(lake: Path, version: int | None, records: list[DataFile]) -> list[str]:
    committed = {(f.key, f.token) for f in records}
    versions, rows = [], []
    for table in TABLES:
        if table == COMMIT_TABLE:
            found, v = records, version
        elif delta.exists(lake, table):
            dt = delta.open_table(lake, table)
            found, v = delta.files(dt), dt.version()
        else:
            found, v = [], None
        versions.append(f"({_quote(table)}, {'null' if v is None else v})")
        rows += [
            f"({_quote(table)}, {_quote(f.lake_rel(table))}, {_quote(f.run)}, {_quote(f.phase)}, "
            f"{_quote(f.scenario)}, {f.episode}, {str((f.key, f.token) in committed).lower()})"
            for f in found
        ]
    statements = [
        "create or replace table lake_snapshot (table_name varchar, version bigint)",
        f"insert into lake_snapshot values {', '.join(versions)}",
        "create or replace table lake_files (table_name varchar, path varchar, run varchar, "
        "phase varchar, scenario varchar, episode integer, committed boolean)",
    ]
    if rows:
        statements.append(f"insert into lake_files values {', '.join(rows)}")
    return statements


# DuckDB 2.0.1's `window_self_join` rewrite (an unordered window aggregate turned into a join of
# two group-bys over copies of the scan) drops the copy's filters on partition columns: a share
# such as `count(*) / sum(count(*)) over (partition by phase)` under `where scenario = 'd40_av75'`
# divided by the count over every scenario. Off on every connection ringlake opens; a DuckDB of
# one's own on the catalog file needs the same line (docs/lake.md).
SAFE_OPTIMIZERS = "set disabled_optimizers = 'window_self_join'"


def _configure(con: duckdb.DuckDBPyConnection, lake: Path) -> None:
    con.execute(f"set file_search_path = {_quote(str(Path(lake).resolve()))}")
    con.execute(SAFE_OPTIMIZERS)


def build_catalog(
    lake: Path,
    install: Callable[[duckdb.DuckDBPyConnection], None] | None = None,
    as_of: int | None = None,
) -> Path:
    """(Re)write `<lake>/catalog.duckdb`: the lake's views at `as_of` (default: the latest
    version), then `install(con)` if given; published atomically. LakeError if there is no lake
    at `lake` (nothing is created then)."""
    lake = Path(lake)
    if not is_lake(lake):
        raise LakeError(f"{lake}: no lake here (no table and no run)")
    statements = view_sql(lake, as_of)

    def write(temp: Path) -> None:
        try:
            with duckdb.connect(str(temp)) as con:
                _configure(con, lake)
                for statement in statements:
                    con.execute(statement)
                if install is not None:
                    install(con)
        except BaseException:  # an interruption included: DuckDB's WAL and spill folder go too
            with contextlib.suppress(OSError):
                temp.with_name(temp.name + ".wal").unlink(missing_ok=True)
            shutil.rmtree(temp.with_name(temp.name + ".tmp"), ignore_errors=True)
            raise

    return publish(catalog_path(lake), write)


_READ_ONLY_STATEMENTS = ("SELECT", "EXPLAIN")


class RefusedStatement(ValueError):
    """A statement a read-only session does not run."""


def connect(
    lake: Path,
    read_only: bool = True,
    sandbox: bool = False,
    memory_limit: str | None = None,
    temp_directory: Path | None = None,
) -> duckdb.DuckDBPyConnection:
    """A connection to the lake's catalog (which must exist: `python -m lake catalog`).

    `memory_limit` (DuckDB's form: `8GB`, `50%`) and `temp_directory` (where a query beyond
    it spills) are set when given. `sandbox`: no file access outside the lake (DuckDB's
    external access off, the lake's folders allowed, configuration locked), for sessions that
    run a user's SQL; DuckDB's own spill files are not subject to it.
    """
    lake = Path(lake)
    path = catalog_path(lake)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no catalog; run `python -m lake catalog --lake {lake}`")
    if read_only:
        # attached to a fresh in-memory database rather than opened: DuckDB shares one open
        # database per path within a process, so a second connect() after a rebuild, while the
        # first is open, would see the old catalog. Attached, each connection reads the file as
        # it is when it connects (under the name `catalog`, the one the file would give).
        con = duckdb.connect(":memory:")
        con.execute(f"attach {_quote(str(path))} as catalog (read_only)")
        con.execute("use catalog")
    else:
        con = duckdb.connect(str(path))
    _configure(con, lake)
    if memory_limit is not None:  # before the lock below
        con.execute(f"set memory_limit = {_quote(memory_limit)}")
    if temp_directory is not None:
        con.execute(f"set temp_directory = {_quote(str(temp_directory))}")
    if sandbox:
        root = str(lake.resolve())
        allowed = [root + "/"] + [f"{d}/" for d in (*TABLES, "runs")]
        con.execute(f"set allowed_directories = [{', '.join(map(_quote, allowed))}]")
        con.execute("set enable_external_access = false")
        con.execute("set lock_configuration = true")
    return con


def check_read_only(con: duckdb.DuckDBPyConnection, sql: str) -> None:
    """RefusedStatement unless every statement of `sql` only reads (SELECT, EXPLAIN; DESCRIBE,
    SHOW and SUMMARIZE are SELECTs)."""
    statements = con.extract_statements(sql)
    if not statements:
        raise RefusedStatement("no statement given")
    for statement in statements:
        kind = str(statement.type).rsplit(".", 1)[-1]
        if kind not in _READ_ONLY_STATEMENTS:
            raise RefusedStatement(
                f"{kind} statements are refused: the lake is read only here "
                "(allowed: SELECT, EXPLAIN, DESCRIBE, SHOW, SUMMARIZE)"
            )
