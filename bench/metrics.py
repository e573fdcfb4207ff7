"""`make bench`, metrics part: the whole metric suite against one plain scan of what it reads.

The suite is every measurement relation of the catalog, each queried once as a user would
(`select * from name()`, rows fetched as Arrow), so relations built on others (`spatial_org`,
`spatial_org_gain`, `pareto`, ...) pay for what they build on again; plus what building the
catalog costs for them: `queries.install` computes the relations' per-step bases at the paper's
parameters into tables when the catalog is built, so each repeat builds a fresh catalog of the
lake (in a temporary directory; the lake's own catalog is left alone) and counts the time of
`install(con)` (macros and tables) as the suite's `materialise` part. Defining the `steps`,
`vehicles`, `episodes` and `runs` views is not counted: the scan needs them too. The reference
is one scan of the same steps columns through the same `steps` view. Scan and suite alternate,
`repeats` times, after one warm-up scan, and the medians are kept. The same ratio in CPU time
(`metrics_cpu_vs_scan`: user + system time of the process, all of DuckDB's threads) is the
steadier measure on a machine that other jobs share: wall time there measures the load as much as
the queries.

`metrics_one_groupby_cpu_vs_scan` is a reference for the suite's floor: one group by of steps
into `step_stats`'s groups (step and lane) with eight plain sums and a count, in CPU time against
the scan's; a suite that reads steps once pays at least that.

Two breakdowns follow, measured once after the repeats on the last catalog: each default table
materialised again on its own (`metrics_materialise_<name>_cpu_vs_scan`, the same statement as
`install`'s), and `metrics_steps_reads`: the rows every scan of the suite reads (the default
tables' builds and every relation's query, counted by DuckDB's profiler: steps, vehicles,
episodes and the tables) per steps row, i.e. how many times the suite reads steps.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import duckdb

from bench.record import figure, print_figures, record_figures
from lake.catalog import _configure, view_sql
from lake.schema import lake_root
from queries.install import DEFAULTS, create, install
from queries.relations import RELATIONS

# the paper's measurements; the building blocks they read (platoon links, dispersion) are paid
# for inside them
SUITE = tuple(name for name in RELATIONS if name not in ("platoon_links", "dispersion"))
# the steps columns the suite reads (besides the partition keys)
SCAN_COLUMNS = (
    "episode",
    "t",
    "veh",
    "cls",
    "lane",
    "pos_m",
    "speed_mps",
    "leader",
    "gap_m",
    "lane_change",
)
SCAN_SQL = "select " + ", ".join(f"max({c})" for c in SCAN_COLUMNS) + " from steps"
MIN_ROWS = 10_000_000  # the lake size the benchmark is meant for
# what any one-pass suite pays at the least: steps grouped by step and lane (the groups of
# `step_stats`'s pass) with nothing but plain sums of the speeds, spacings and rewards it reads
ONE_GROUPBY_SQL = (
    "select count(*), sum(speed_mps), sum(speed_mps * speed_mps), sum(gap_m), "
    "sum(gap_m * gap_m), sum(reward), sum(pos_m), sum(leader), sum(lane_change) "
    "from steps group by run, phase, scenario, episode, t, lane"
)


def _timed(con: duckdb.DuckDBPyConnection, sql: str) -> tuple[float, float]:
    """Wall and CPU time of running `sql` and fetching its rows [s]."""
    t0, c0 = time.perf_counter(), time.process_time()
    con.sql(sql).to_arrow_table()
    return time.perf_counter() - t0, time.process_time() - c0


def _build(lake: Path, path: Path) -> tuple[duckdb.DuckDBPyConnection, tuple[float, float]]:
    """A catalog of `lake` at `path`, built as `build_catalog` does, and the wall and CPU time
    installing the relations of `queries` took [s]."""
    con = duckdb.connect(str(path))
    _configure(con, lake)
    for statement in view_sql(lake):
        con.execute(statement)
    t0, c0 = time.perf_counter(), time.process_time()
    install(con)
    con.commit()
    return con, (time.perf_counter() - t0, time.process_time() - c0)


def _rows_read(con: duckdb.DuckDBPyConnection, run: Callable[[], None], profile: Path) -> int:
    """The rows the scans of `run` (one statement) read, from DuckDB's profile of it."""
    con.execute("pragma enable_profiling = 'json'")
    con.execute(f"pragma profiling_output = '{profile}'")
    try:
        run()
    finally:
        con.execute("pragma disable_profiling")
    return int(json.loads(profile.read_text())["query"]["total_rows_scanned"])


def _breakdown(
    con: duckdb.DuckDBPyConnection, tmp: Path, scan_cpu_s: float, rows: int
) -> list[dict[str, Any]]:
    """Each default table's build in CPU time against the scan's, and the suite's reads of steps."""
    figures, read = [], 0
    for name in DEFAULTS:
        c0 = time.process_time()
        create(con, f"{name}_defaults")
        cpu_s = time.process_time() - c0
        figures.append(
            figure(f"metrics_materialise_{name}_cpu_vs_scan", cpu_s, "s", scan_cpu_s, "-")
        )
        read += _rows_read(con, lambda n=name: create(con, f"{n}_defaults"), tmp / "p.json")
    for name in SUITE:
        sql = f"select * from {name}()"
        read += _rows_read(con, lambda q=sql: con.sql(q).to_arrow_table(), tmp / "p.json")
    figures.append(figure("metrics_steps_reads", read, "rows", rows, "<= 3"))
    return figures


def bench_metrics(lake: Path, repeats: int = 3) -> list[dict[str, Any]]:
    """Figures: `metrics_vs_scan` (suite time against scan time), its parts, the same in CPU
    time, lake size."""
    scans, suites, builds, groupbys = [], [], [], []
    per_relation: dict[str, list[tuple[float, float]]] = {name: [] for name in SUITE}
    with tempfile.TemporaryDirectory(prefix="ringlake-bench-") as tmp:
        for repeat in range(repeats):
            con, build_s = _build(lake, Path(tmp) / f"catalog-{repeat}.duckdb")
            with con:
                if repeat == 0:
                    (rows,) = con.sql("select count(*) from steps").fetchall()[0]
                    _timed(con, SCAN_SQL)
                scans.append(_timed(con, SCAN_SQL))
                groupbys.append(_timed(con, ONE_GROUPBY_SQL))
                for name in SUITE:
                    per_relation[name].append(_timed(con, f"select * from {name}()"))
                if repeat == repeats - 1:
                    scan_cpu_s = statistics.median(s[1] for s in scans)
                    breakdown = _breakdown(con, Path(tmp), scan_cpu_s, rows)
            builds.append(build_s)
            build_wall_s, build_cpu_s = build_s
            suites.append(
                (
                    build_wall_s + sum(times[-1][0] for times in per_relation.values()),
                    build_cpu_s + sum(times[-1][1] for times in per_relation.values()),
                )
            )
    scan_s, scan_cpu_s = (statistics.median(s[i] for s in scans) for i in (0, 1))

    def median(times: list[tuple[float, float]], i: int = 0) -> float:
        return statistics.median(t[i] for t in times)

    figures = [figure("metrics_vs_scan", median(suites), "s", scan_s, "<= 3")]
    figures.append(figure("metrics_cpu_vs_scan", median(suites, 1), "s", scan_cpu_s, "<= 3"))
    figures.append(
        figure("metrics_one_groupby_cpu_vs_scan", median(groupbys, 1), "s", scan_cpu_s, "-")
    )
    figures.append(figure("metrics_materialise_vs_scan", median(builds), "s", scan_s, "-"))
    figures.append(
        figure("metrics_materialise_cpu_vs_scan", median(builds, 1), "s", scan_cpu_s, "-")
    )
    figures += [
        figure(f"metrics_{name}_vs_scan", median(times), "s", scan_s, "-")
        for name, times in per_relation.items()
    ]
    figures += breakdown
    figures.append(figure("metrics_lake_rows", rows, "rows", MIN_ROWS, ">= 1"))
    return figures


def parser() -> argparse.ArgumentParser:
    """The argument parser of `python -m bench.metrics` (`main` runs what it parses)."""
    parser = argparse.ArgumentParser(prog="python -m bench.metrics", description=__doc__)
    parser.add_argument("--lake", help="lake root (default: $RINGLAKE_LAKE or data/lake)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--record", action="store_true", help="merge into reports/bench.json")
    return parser


def main(argv: list[str] | None = None) -> None:
    args = parser().parse_args(argv)
    figures = bench_metrics(lake_root(args.lake), args.repeats)
    print_figures(figures)
    if args.record:
        record_figures(figures)


if __name__ == "__main__":
    main()
