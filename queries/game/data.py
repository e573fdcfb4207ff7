"""What the game benchmark reads from the lake: its relations, called with parameters bound."""

from __future__ import annotations

import json
from typing import Any

import duckdb
import polars as pl

from queries.game.model import Game, V0Treatment, game_from_profile
from queries.relations import fetch

WINDOWS = ("loaded", "equilibrium")


def _frame(con: duckdb.DuckDBPyConnection, name: str, **params: Any) -> pl.DataFrame:
    return pl.from_arrow(fetch(con, name, **params))


def run_game(con: duckdb.DuckDBPyConnection, run: str, v0: V0Treatment = "mean") -> Game:
    """The benchmark with the run's parameters, from its profile snapshot."""
    rows = fetch(con, "runs", run=run).to_pylist()
    if not rows:
        raise LookupError(f"run {run!r}: not in the lake")
    profile = rows[0]["profile"]
    return game_from_profile(json.loads(profile) if isinstance(profile, str) else profile, v0=v0)


def load_cells(
    con: duckdb.DuckDBPyConnection,
    run: str,
    *,
    dx_m: float = 250.0,
    dt_s: float = 8.0,
    from_s: float | None = None,
    window: str = "loaded",
) -> pl.DataFrame:
    """Per eval or baseline Edie cell (`benchmark_cells`): class densities [vpm], speeds [m/s],
    flow [veh/h/lane]; from `from_s` on (default: the run's loading period)."""
    if window not in WINDOWS:
        raise ValueError(f"window = {window!r}: must be one of {', '.join(WINDOWS)}")
    return _frame(
        con, "benchmark_cells", of_run=run, window_kind=window, dx_m=dx_m, dt_s=dt_s, from_s=from_s
    )


def load_single_class_fd(
    con: duckdb.DuckDBPyConnection,
    run: str,
    *,
    dx_m: float = 250.0,
    dt_s: float = 8.0,
    from_s: float | None = None,
) -> pl.DataFrame:
    """Per Edie cell of the run's single-class rings' baseline episodes (`single_class_fd`):
    `cls`, density [veh/mile/lane], flow [veh/h/lane]; from `from_s` on (default: the run's
    loading period)."""
    return _frame(con, "single_class_fd", of_run=run, dx_m=dx_m, dt_s=dt_s, from_s=from_s)


def run_lanes(con: duckdb.DuckDBPyConnection, run: str) -> int:
    """The run's lanes, from its profile (`config`)."""
    rows = fetch(con, "config", run=run).column("lanes").to_pylist()
    if not rows:
        raise LookupError(f"run {run!r}: not in the lake")
    return int(rows[0])


def load_cell_gains(
    con: duckdb.DuckDBPyConnection, run: str, *, dt_s: float = 8.0, from_s: float | None = None
) -> pl.DataFrame:
    """Mean spatial organisation gain per eval episode and Edie interval (`cell_gains`)."""
    return _frame(con, "cell_gains", of_run=run, dt_s=dt_s, from_s=from_s)


def load_step_gains(
    con: duckdb.DuckDBPyConnection, run: str, *, from_s: float | None = None
) -> pl.DataFrame:
    """Spatial organisation gain per eval episode and step, with the ring's class densities
    (`step_gains`)."""
    return _frame(con, "step_gains", of_run=run, from_s=from_s)
