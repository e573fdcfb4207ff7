"""What every figure of a report reads: one run of the lake, through its catalog.

The game benchmark (`queries.game.headline`) is computed once per report, on first use; a lake
that cannot feed it (no eval or baseline phase yet) gives a `Missing` that every figure built on
it passes on.
"""

from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import dataclass, field
from typing import Any

import altair as alt
import duckdb
import polars as pl

from queries.game.headline import Benchmark, benchmark, headline
from viz.report.style import rows
from viz.sources import Missing


@dataclass(frozen=True)
class Figure:
    """One drawn figure: an Altair chart with its caption (and, optionally, a table under it)."""

    key: str
    title: str
    caption: str
    chart: Any  # an Altair top-level chart
    table_html: str = ""


@dataclass
class Context:
    con: duckdb.DuckDBPyConnection
    run: str
    idm_run: str | None = None  # the run whose single-class rings the IDM figure checks
    episode: str | None = None  # the time-space diagram's "SCENARIO/EPISODE" (None: first eval)
    # the Edie cells the game benchmark reads: each episode's equilibrium window, as the paper
    # and `queries summary` (default), or every cell after loading (`--window loaded`)
    window: str = "equilibrium"
    # The rows of the figure being built, by name: a chart refers to its data by name, so that
    # Altair validates the chart without walking every data row (which is most of the time).
    datasets: dict[str, list[dict[str, Any]]] = field(default_factory=dict)

    def data(self, df: pl.DataFrame, digits: int = 4) -> alt.Data:
        """`df` as named chart data; `write_report` puts the rows in the figure's spec."""
        values = rows(df, digits)
        digest = hashlib.sha1(json.dumps(values, default=str).encode()).hexdigest()[:16]
        self.datasets[f"data-{digest}"] = values
        return alt.Data(name=f"data-{digest}")

    @functools.cached_property
    def phases(self) -> dict[str, int]:
        """Committed episodes per phase of the run."""
        counts = self.con.execute(
            "select phase, count(*) from episodes where run = ? group by phase", [self.run]
        ).fetchall()
        return dict(counts)

    @functools.cached_property
    def loading_s(self) -> float:
        """The run's loading period, from its profile (`config`) [s]."""
        rows = self.con.execute("select loading_s from config where run = ?", [self.run]).fetchall()
        return rows[0][0]

    def need(self, *, phases: tuple[str, ...] = ()) -> Missing | None:
        """A `Missing` for the first phase without episodes, else None."""
        for phase in phases:
            if not self.phases.get(phase):
                present = ", ".join(sorted(self.phases)) or "none"
                return Missing(
                    f"phase {phase}",
                    f"run {self.run!r} has no committed {phase} episodes (phases present: "
                    f"{present})",
                )
        return None

    def one(self, sql: str, params: list | None = None) -> tuple | None:
        """The first row of `sql`, or None; the whole result is fetched, so the connection is
        free for the next statement."""
        rows = self.con.execute(sql, params or []).fetchall()
        return rows[0] if rows else None

    def frame(self, sql: str, params: list | None = None) -> pl.DataFrame:
        return pl.from_arrow(self.con.sql(sql, params=params or None).to_arrow_table())

    @functools.cached_property
    def benchmark(self) -> Benchmark | Missing:
        """The run's `queries.game.headline.Benchmark`, or a `Missing` saying why there is none."""
        return self.need(phases=("eval", "baseline")) or benchmark(
            self.con, self.run, idm_run=self.idm_run, window=self.window
        )

    @functools.cached_property
    def headline(self) -> dict[str, Any] | Missing:
        """The `python -m queries summary --json` object of the run (the same window)."""
        b = self.benchmark
        if isinstance(b, Missing):
            return b
        return headline(b)
