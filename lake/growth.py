"""A catalog that grows with the lake: `grow_catalog` appends the rows of the episodes committed
since the catalog was built, rather than recomputing every episode's.

A catalog it writes records what it was built from in the table `catalog_stamp` (key, value):
`code`, what computes the rows (the caller's stamp of the relations it installs, with the lake's
schemas), `run:<run>` for each run (the SHA-256 of its profile snapshot and code version in
run.json) and `episodes_version`, the episodes table version it holds (also in `lake_snapshot`).
A later call reads the episodes table at its latest version and compares its committed episodes
with the catalog's (`lake_files`). The new ones are installed alone into a scratch catalog (the
lake's views over their files only, then `install`); in a copy of the catalog, the lake's views
and snapshot tables are rewritten at the new version, the scratch's per-episode tables
(`appendable`: a row depends on its own episode and its run's profile only) are appended, and its
other tables (per run or constant, such as `config` and `units`) replace the copy's. The copy is
published atomically, as `build_catalog` publishes.

It falls back to a full rebuild (`build_catalog`) and says why when there is no catalog yet, or
the catalog records no stamp, another code, another profile or code version of one of its runs,
or an episode that is no longer committed (retracted), and when a version is pinned (`as_of`).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import shutil
import tempfile
from collections.abc import Callable, Collection
from dataclasses import dataclass
from pathlib import Path

import duckdb

from lake.catalog import (
    LakeError,
    _configure,
    _quote,
    build_catalog,
    lake_views,
    snapshot,
    views_of,
)
from lake.layout import COMMIT_TABLE, catalog_path, is_lake
from lake.publish import publish
from lake.schema import SCHEMAS

STAMP_TABLE = "catalog_stamp"
# the tables `views_of` writes: rewritten at every growth, never appended
OWN_TABLES = ("lake_snapshot", "lake_files")


@dataclass(frozen=True)
class Growth:
    """What `grow_catalog` did: the catalog it wrote, whether it rebuilt it in full and why, or
    how many episodes it appended."""

    path: Path
    full: bool
    reason: str  # a full rebuild's reason, or what was appended
    added: int  # the episodes whose rows were computed

    def __str__(self) -> str:
        return f"{'full rebuild' if self.full else 'incremental'}: {self.reason}"


def _sha256(value: object) -> str:
    return hashlib.sha256(json.dumps(value, sort_keys=True).encode()).hexdigest()


def run_stamps(lake: Path) -> dict[str, str]:
    """Per run of the lake, the SHA-256 of its profile snapshot and code version (run.json)."""
    out = {}
    for path in sorted((Path(lake) / "runs").glob("run=*/run.json")):
        recorded = json.loads(path.read_text())
        out[path.parent.name.removeprefix("run=")] = _sha256(
            [recorded.get("profile"), recorded.get("code_version")]
        )
    return out


def stamp_of(lake: Path, code: str) -> dict[str, str]:
    """The stamp a catalog of `lake` built now with relations of stamp `code` records."""
    schemas = _sha256({name: str(schema) for name, schema in SCHEMAS.items()})
    stamp = {"code": _sha256([code, schemas])}
    return stamp | {f"run:{run}": sha for run, sha in run_stamps(lake).items()}


def _write_stamp(con: duckdb.DuckDBPyConnection, stamp: dict[str, str]) -> None:
    con.execute(f"create or replace table {STAMP_TABLE} (key varchar, value varchar)")
    con.executemany(f"insert into {STAMP_TABLE} values (?, ?)", sorted(stamp.items()))
    con.execute(
        f"insert into {STAMP_TABLE} select 'episodes_version', cast(version as varchar) "
        f"from lake_snapshot where table_name = '{COMMIT_TABLE}'"
    )


def _recorded(path: Path) -> tuple[dict[str, str], set[str]] | None:
    """(its stamp, its committed episodes' records) of the catalog at `path`; None without a
    stamp (built by `lake catalog` or an older ringlake)."""
    with duckdb.connect(str(path), read_only=True) as con:
        tables = {
            name for (name,) in con.execute("select table_name from duckdb_tables()").fetchall()
        }
        if STAMP_TABLE not in tables or "lake_files" not in tables:
            return None
        stamp = dict(con.execute(f"select key, value from {STAMP_TABLE}").fetchall())
        held = con.execute(
            "select path from lake_files where table_name = ? and committed", [COMMIT_TABLE]
        ).fetchall()
    return stamp, {p for (p,) in held}


def _why_full(
    recorded: tuple[dict[str, str], set[str]] | None, stamp: dict[str, str], committed: set[str]
) -> str | None:
    """Why the catalog that `_recorded` read as `recorded` cannot grow into one of `stamp` and
    `committed`; None if it can."""
    if recorded is None:
        return "the catalog records no build stamp (built by `lake catalog` or an older ringlake)"
    old, held = recorded
    if old.get("code") != stamp["code"]:
        return "the code of the relations or of the lake's schemas changed"
    changed = sorted(
        key.removeprefix("run:")
        for key, value in old.items()
        if key.startswith("run:") and stamp.get(key) != value
    )
    if changed:
        return f"the profile or code version of run {', '.join(changed)} changed"
    gone = held - committed
    if gone:
        return f"{len(gone)} episodes of the catalog are no longer committed (retracted)"
    return None


def grow_catalog(
    lake: Path,
    install: Callable[[duckdb.DuckDBPyConnection], None],
    appendable: Collection[str],
    code: str,
    as_of: int | None = None,
    full: bool = False,
    install_tables: Callable[[duckdb.DuckDBPyConnection], None] | None = None,
) -> Growth:
    """(Re)write `<lake>/catalog.duckdb` with the relations `install` adds, computing only the
    rows of the episodes committed since it was built where it can (the module says when),
    else in full (`full` forces it). `appendable`: the tables `install` creates whose rows are
    per episode; `code`: a stamp of what `install` computes (a change rebuilds in full);
    `install_tables`: what computes the new episodes' rows, the part of `install` that creates
    its tables and what they read (default: `install`; the copied catalog has its macros and
    views already). LakeError if there is no lake at `lake`."""
    lake = Path(lake)
    if not is_lake(lake):
        raise LakeError(f"{lake}: no lake here (no table and no run)")
    path = catalog_path(lake)
    stamp = stamp_of(lake, code)
    version, records = snapshot(lake, as_of)
    committed = {f.lake_rel(COMMIT_TABLE): f for f in records}
    if full:
        why = "asked for (--full)"
    elif as_of is not None:
        why = f"pinned to version {as_of} (--as-of)"
    elif not path.is_file():
        why = "no catalog yet"
    else:
        recorded = _recorded(path)
        why = _why_full(recorded, stamp, set(committed))
    if why is not None:

        def install_stamped(con: duckdb.DuckDBPyConnection) -> None:
            install(con)
            _write_stamp(con, stamp)

        return Growth(build_catalog(lake, install_stamped, as_of), True, why, len(records))
    held = recorded[1]
    added = [f for rel, f in committed.items() if rel not in held]

    def write(temp: Path) -> None:
        shutil.copyfile(path, temp)
        scratch_dir = Path(tempfile.mkdtemp(prefix="ringlake-growth-"))
        scratch = scratch_dir / "added.duckdb"
        try:
            with duckdb.connect(str(scratch)) as con:
                _configure(con, lake)
                # the views over the new episodes' files alone; the snapshot tables are the copy's
                for statement in lake_views(lake, added):
                    con.execute(statement)
                (install_tables or install)(con)
            with duckdb.connect(str(temp)) as con:
                _configure(con, lake)
                for statement in views_of(lake, version, records):
                    con.execute(statement)
                con.execute(f"attach {_quote(str(scratch))} as added (read_only)")
                tables = con.execute(
                    "select table_name from duckdb_tables() where database_name = 'added'"
                ).fetchall()
                for (table,) in tables:
                    if table in OWN_TABLES:
                        continue
                    if table in appendable:
                        con.execute(f"insert into {table} select * from added.{table}")
                    else:
                        con.execute(f"create or replace table {table} as from added.{table}")
                con.execute("detach added")
                _write_stamp(con, stamp)
        except BaseException:
            with contextlib.suppress(OSError):
                temp.with_name(temp.name + ".wal").unlink(missing_ok=True)
            raise
        finally:
            shutil.rmtree(scratch_dir, ignore_errors=True)

    publish(path, write)
    reason = f"{len(added)} new episodes appended (episodes table version {version})"
    return Growth(path, False, reason, len(added))
