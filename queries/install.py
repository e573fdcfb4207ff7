"""Installing the relations into a catalog: `install(con)`, in the manifest's order.

`MANIFEST` lists every relation in dependency order, as dbt's `ref()` graph would run it: a
relation comes after those it reads (DuckDB binds a macro's body when it is created). Each name
is one `.sql` file under `queries/sql/` defining that relation and nothing else: `staging/`
(what every metric reads), `metrics/`, `game/` (what the bargaining-game benchmark reads),
`tests/` (data tests) and `materialised/`, the tables computed when the catalog is built:

- `units`: the unit factors of `queries.units`, bound into the `unit_factors` macro (`BOUND`);
- `<name>_defaults` for each name of `DEFAULTS`: the relation `<name>` at its default parameters
  for every phase but train, from its source relation (`<name>_from_steps()` or
  `<name>_from_stats()`, named in the file); `<name>` reads the table at the defaults and its
  source otherwise (each `<name>.sql` says how).
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Collection
from pathlib import Path

import duckdb

from lake.growth import Growth, grow_catalog
from queries.units import SQL_FACTORS

SQL_DIR = Path(__file__).resolve().parent / "sql"

# the values bound into a file's `$name` parameters when it runs
BOUND = {"units": SQL_FACTORS}

# the one scalar macro that declares every parameter's default (`parameter_defaults()`: a struct)
PARAMETERS = "parameter_defaults"

MANIFEST = (
    # staging: the lake's records and the runs' profiles, renamed and typed
    "catalog_relations",
    "parameter_defaults",
    "unit_factors",
    "units",
    "config",
    "episode_records",
    "vehicle_records",
    "fleets",
    "vehicle_fleets",
    # intermediate: the shared relations the metrics aggregate
    "twins",
    "step_features",
    "step_stats_from_steps",
    "step_stats_defaults",
    "step_stats",
    "step_counts",
    "episode_stats",
    # metrics
    "dispersion",
    "lane_change_freq_from_stats",
    "lane_change_freq_defaults",
    "lane_change_freq",
    "lane_change_summary",
    "fleet_lane_changes",
    "fleet_speeds",
    "edie_cells_from_steps",
    "edie_cells_defaults",
    "edie_cells",
    "platoon_links",
    "platoon_members",
    "platoons",
    "hellinger",
    "spatial_org",
    "spatial_org_gain",
    "spatial_org_gain_summary",
    "equilibrium",
    "pareto_windows",
    "pareto",
    "fleet_pareto",
    "policy_check",
    "policy_gain_split",
    "convergence",
    "run_compare",
    # game: what the bargaining-game benchmark reads
    "benchmark_cells",
    "single_class_fd",
    "cell_gains",
    "step_gains",
    # data tests: queries that must return no rows
    "test_actions_in_range",
    "test_moves_match_speeds",
    "test_step_matches_profile",
    "test_steps_committed",
    "test_steps_keys_not_null",
    "test_steps_unique",
    "test_twins_share_seed",
)

# The relations whose default-parameter table `<name>_defaults` is built with the catalog, one
# pass over steps each at most: `step_stats` (every per-step value, one row per step;
# `step_counts`, `platoon_links`, `hellinger` and `policy_check` select from it) and `edie_cells`;
# and `lane_change_freq`, from `step_stats()` (i.e. its table at the defaults) and the vehicles.
DEFAULTS = tuple(
    n.removesuffix("_defaults") for n in MANIFEST if n.endswith("_defaults") and n != PARAMETERS
)


# The tables whose every row depends on its own episode (and its run's profile) only: a growing
# catalog (`lake.growth`) appends the rows of the new episodes to them; the other tables `install`
# creates (`config`, per run, and `units`) it replaces.
APPENDABLE = ("episode_records", "vehicle_records", *(f"{n}_defaults" for n in DEFAULTS))
# The other tables: of the runs' profiles or constant, replaced whole (a new table goes into one
# of the two; tests/test_catalog_growth.py checks it).
WHOLE = ("units", "config")


def code_stamp(sql_dir: Path = SQL_DIR) -> str:
    """SHA-256 of what `install` computes: the manifest, its files' text and the BOUND values (a
    growing catalog built from another stamp is rebuilt in full)."""
    files, digest = sql_files(sql_dir), hashlib.sha256()
    for name in MANIFEST:
        digest.update(f"{name}\n".encode() + files[name].read_bytes())
    digest.update(json.dumps(BOUND, sort_keys=True).encode())
    return digest.hexdigest()


def sql_files(sql_dir: Path = SQL_DIR) -> dict[str, Path]:
    """Every relation file under `sql_dir` (`queries/sql/`), by relation name (its file name)."""
    files: dict[str, Path] = {}
    for path in sorted(Path(sql_dir).glob("*/*.sql")):
        if path.stem in files:
            raise ValueError(f"{path}: relation {path.stem!r} is also in {files[path.stem]}")
        files[path.stem] = path
    return files


def create(con: duckdb.DuckDBPyConnection, name: str, files: dict[str, Path] | None = None) -> None:
    """Run the `.sql` file of the relation `name` (of `files`, default: `sql_files()`) in `con`
    with its `BOUND` values; e.g. rebuild one table of `materialised/` in a built catalog."""
    con.execute((files or sql_files())[name].read_text(), BOUND.get(name))


def reads(name: str, files: dict[str, Path] | None = None) -> set[str]:
    """The relations of `MANIFEST` that the file of `name` names outside its comments (what it
    reads, or a column of one of their names: one relation too many is created, never one too
    few, which the create would refuse)."""
    code = re.sub(r"--[^\n]*", "", (files or sql_files())[name].read_text())
    return {other for other in MANIFEST if other != name and re.search(rf"\b{other}\b", code)}


def needed_by(names: Collection[str], files: dict[str, Path] | None = None) -> tuple[str, ...]:
    """`names` and every relation they read, directly or not, in the manifest's order."""
    files = files or sql_files()
    needed, todo = set(), list(names)
    while todo:
        name = todo.pop()
        if name not in needed:
            needed.add(name)
            todo += reads(name, files)
    return tuple(name for name in MANIFEST if name in needed)


def install(con: duckdb.DuckDBPyConnection, sql_dir: Path = SQL_DIR) -> None:
    """Create every relation of `MANIFEST` in `con` (a catalog holding the lake's own views),
    from the files under `sql_dir` (default `queries/sql/`; a test installs an edited copy)."""
    files = sql_files(sql_dir)
    unlisted = sorted(set(files) - set(MANIFEST))
    if unlisted:
        raise ValueError(f"queries/sql: {', '.join(unlisted)} not in queries.install.MANIFEST")
    for name in MANIFEST:
        create(con, name, files)


def install_tables(con: duckdb.DuckDBPyConnection, sql_dir: Path = SQL_DIR) -> None:
    """Create the tables `install` creates (`APPENDABLE`, `WHOLE`) and only what they read: what
    a growing catalog computes for its new episodes (`lake.growth`), whose copied catalog holds
    every macro and view already; the rest of the manifest would cost a create each (about 0.3 s
    of CPU time for the 37 others)."""
    files = sql_files(sql_dir)
    for name in needed_by((*APPENDABLE, *WHOLE), files):
        create(con, name, files)


def grow(lake: Path, as_of: int | None = None, full: bool = False) -> Growth:
    """Bring `lake`'s catalog up to date with these relations: `lake.growth.grow_catalog` with
    this manifest's `install`, `install_tables`, appendable tables and code stamp."""
    return grow_catalog(
        lake, install, APPENDABLE, code_stamp(), as_of=as_of, full=full,
        install_tables=install_tables,
    )  # fmt: skip
