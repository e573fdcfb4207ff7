"""`make bench`, metrics part: the whole metric suite against one plain scan of what it reads.

The suite is every measurement relation of the catalog, each queried once as a user would
(`select * from name()`, rows fetched as Arrow), so relations built on others (`spatial_org`,
`spatial_org_gain`, `pareto`, ...) pay for what they build on again. The reference is one scan
of the same steps columns through the same `steps` view. Scan and suite alternate, `repeats`
times, after one warm-up scan, and the medians are kept.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path
from typing import Any

import duckdb

from lake.bench import figure, print_figures, record_figures
from lake.catalog import connect
from lake.schema import lake_root

SUITE = (
    "edie_cells",
    "lane_change_freq",
    "lane_change_summary",
    "platoons",
    "hellinger",
    "spatial_org",
    "spatial_org_gain",
    "spatial_org_gain_summary",
    "equilibrium",
    "pareto",
)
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


def _timed(con: duckdb.DuckDBPyConnection, sql: str) -> float:
    """Wall time of running `sql` and fetching its rows [s]."""
    t0 = time.perf_counter()
    con.sql(sql).to_arrow_table()
    return time.perf_counter() - t0


def bench_metrics(lake: Path, repeats: int = 3) -> list[dict[str, Any]]:
    """Figures: `metrics_vs_scan` (suite time against scan time), one per relation, lake size."""
    with connect(lake) as con:
        (rows,) = con.sql("select count(*) from steps").fetchall()[0]
        _timed(con, SCAN_SQL)
        scans, suites = [], []
        per_relation: dict[str, list[float]] = {name: [] for name in SUITE}
        for _ in range(repeats):
            scans.append(_timed(con, SCAN_SQL))
            for name in SUITE:
                per_relation[name].append(_timed(con, f"select * from {name}()"))
            suites.append(sum(times[-1] for times in per_relation.values()))
    scan_s = statistics.median(scans)
    figures = [figure("metrics_vs_scan", statistics.median(suites), "s", scan_s, "<= 3")]
    figures += [
        figure(f"metrics_{name}_vs_scan", statistics.median(times), "s", scan_s, "-")
        for name, times in per_relation.items()
    ]
    figures.append(figure("metrics_lake_rows", rows, "rows", MIN_ROWS, ">= 1"))
    return figures


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m queries.bench", description=__doc__)
    parser.add_argument("--lake", help="lake root (default: $RINGLAKE_LAKE or data/lake)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--record", action="store_true", help="merge into reports/bench.json")
    args = parser.parse_args(argv)
    figures = bench_metrics(lake_root(args.lake), args.repeats)
    print_figures(figures)
    if args.record:
        record_figures(figures)


if __name__ == "__main__":
    main()
