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

from pathlib import Path

import duckdb

from queries.units import SQL_FACTORS

SQL_DIR = Path(__file__).resolve().parent / "sql"

# the values bound into a file's `$name` parameters when it runs
BOUND = {"units": SQL_FACTORS}

MANIFEST = (
    # staging: what every metric reads
    "catalog_relations",
    "unit_factors",
    "units",
    "config",
    "episode_records",
    "vehicle_records",
    "fleets",
    "vehicle_fleets",
    "step_features",
    "step_stats_from_steps",
    "step_stats_defaults",
    "step_stats",
    "step_counts",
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
DEFAULTS = tuple(n.removesuffix("_defaults") for n in MANIFEST if n.endswith("_defaults"))


def sql_files() -> dict[str, Path]:
    """Every relation file under `queries/sql/`, by relation name (its file name)."""
    files: dict[str, Path] = {}
    for path in sorted(SQL_DIR.glob("*/*.sql")):
        if path.stem in files:
            raise ValueError(f"{path}: relation {path.stem!r} is also in {files[path.stem]}")
        files[path.stem] = path
    return files


def create(con: duckdb.DuckDBPyConnection, name: str, files: dict[str, Path] | None = None) -> None:
    """Run the `.sql` file of the relation `name` (of `files`, default: `sql_files()`) in `con`
    with its `BOUND` values; e.g. rebuild one table of `materialised/` in a built catalog."""
    con.execute((files or sql_files())[name].read_text(), BOUND.get(name))


def install(con: duckdb.DuckDBPyConnection) -> None:
    """Create every relation of `MANIFEST` in `con` (a catalog holding the lake's own views)."""
    files = sql_files()
    unlisted = sorted(set(files) - set(MANIFEST))
    if unlisted:
        raise ValueError(f"queries/sql: {', '.join(unlisted)} not in queries.install.MANIFEST")
    for name in MANIFEST:
        create(con, name, files)
