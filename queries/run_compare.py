"""`ringlake compare --run A --run B ...`: one policy against others on the seeds they share.

The numbers are the catalog relation `run_compare` (queries/sql/metrics/run_compare.sql, which
says what each column is); this adds each paired t test's two-sided p value (the relation gives
t and its degrees of freedom; DuckDB has no t distribution) and prints or exports the rows.
"""

from __future__ import annotations

import argparse
import math
import sys

import duckdb
import pyarrow as pa
import pyarrow.compute as pc
from scipy import stats

from lake.catalog import connect
from lake.cli import OneLineParser
from lake.export import FORMATS, ExportError, check_output, emit
from lake.layout import check_name, lake_root
from lake.schema import PHASES
from queries.relations import fetch

USAGE_ERROR = 2
ARMS = tuple(p for p in PHASES if p != "train")  # the phases a policy is evaluated in
SHOWN = (  # the columns of the default table (4 decimals); --all-columns shows every column
    "run_b", "phase_b", "scenario", "cls", "n_pairs", "speed_diff_mps", "speed_diff_se_mps",
    "speed_p", "reward_diff", "reward_diff_se", "reward_p", "lane_changes_a", "lane_changes_b",
    "eq_pairs", "eq_ratio", "eq_no_worse",
)  # fmt: skip

HELP = """\
Compare the evaluation episodes of one policy (the first --run's --phase, by default its
`eval`: the built-in DQN, or the policy an environment run recorded) with every policy of
the other runs (their eval, keep, random, seek and baseline episodes; with one --run, its
own), on the seeds they share: per scenario and class, the mean speed and AV reward
differences (a - b) with their standard errors and a paired t test (two-sided p), lane
changes per vehicle and episode, and the equilibrium verdict (the class's mean speed in a's
equilibrium windows, a against b). Relation: run_compare() in the catalog."""

EXAMPLE = """\
examples:
  ringlake compare --run my_ppo --run repro
  ringlake compare --run repro --phase seek --run repro --scenario d40_av50
  ringlake compare --run my_ppo --run repro --format csv --output compare.csv"""


def p_values(t: pa.ChunkedArray, diff: pa.ChunkedArray, n: pa.ChunkedArray) -> pa.Array:
    """The two-sided p value of each paired t statistic (df = n - 1). Where the differences
    have no spread, t is undefined: p is 1 if they are all 0, else 0; null with fewer than 2
    pairs or no differences."""
    out = []
    for t_k, d_k, n_k in zip(t.to_pylist(), diff.to_pylist(), n.to_pylist(), strict=True):
        if n_k is None or n_k < 2 or d_k is None:
            out.append(None)
        elif t_k is None or not math.isfinite(t_k):
            out.append(1.0 if d_k == 0 else 0.0)
        else:
            out.append(float(2 * stats.t.sf(abs(t_k), n_k - 1)))
    return pa.array(out, pa.float64())


def compare(
    con: duckdb.DuckDBPyConnection,
    runs: list[str],
    phase: str = "eval",
    scenario: str | None = None,
    tau: float = 0.0,
    from_s: float | None = None,
) -> pa.Table:
    """`run_compare`'s rows of arm (runs[0], phase) against the other runs' arms (or, with one
    run, its own), with the p values; ordered by the other arm, scenario and class."""
    params = {"runs": sorted(set(runs)), "tau": tau}
    if from_s is not None:
        params["from_s"] = from_s
    table = fetch(con, "run_compare", **params)
    others = [r for r in runs[1:] if r != runs[0]] or runs[:1]
    keep = pc.and_(
        pc.and_(pc.equal(table["run_a"], runs[0]), pc.equal(table["phase_a"], phase)),
        pc.is_in(table["run_b"], pa.array(others)),
    )
    if scenario is not None:
        keep = pc.and_(keep, pc.equal(table["scenario"], scenario))
    table = table.filter(keep)
    n = table["n_pairs"]
    for what in ("speed", "reward"):
        diff = "speed_diff_mps" if what == "speed" else "reward_diff"
        p = p_values(table[f"{what}_t"], table[diff], n)
        table = table.add_column(table.column_names.index(f"{what}_t") + 1, f"{what}_p", p)
    return table.sort_by([("run_b", "ascending"), ("phase_b", "ascending"),
                          ("scenario", "ascending"), ("cls", "ascending")])  # fmt: skip


def _error(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return USAGE_ERROR


def parser() -> OneLineParser:
    """The argument parser of `ringlake compare` (`main` runs what it parses)."""
    parser = OneLineParser(
        prog="ringlake compare",
        description=HELP,
        epilog=EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--lake", help="lake root (default: $RINGLAKE_LAKE or data/lake)")
    parser.add_argument(
        "--run", action="append", required=True, metavar="RUN",
        help="a run; the first is compared with the others (repeat: --run A --run B)",
    )  # fmt: skip
    parser.add_argument(
        "--phase", default="eval", choices=ARMS, help="the first run's policy (default eval)"
    )
    parser.add_argument("--scenario", help="one scenario only (default: every shared one)")
    parser.add_argument(
        "--tau", type=float, default=0.0,
        help="the equilibrium verdict's tolerance: a no worse than (1 - tau) b (default 0)",
    )  # fmt: skip
    parser.add_argument(
        "--from-s", type=float, help="measure from this time [s] (default: each run's loading_s)"
    )
    parser.add_argument("--format", choices=FORMATS, default="table", help="default table")
    parser.add_argument("--output", help="write into this file instead of stdout")
    parser.add_argument(
        "--all-columns", action="store_true", help="every column in the table (csv, json and "
        "parquet always hold every column)",
    )  # fmt: skip
    return parser


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        runs = [check_name("--run", r) for r in args.run]
        output = check_output(args.format, args.output)
    except (ValueError, ExportError) as e:
        return _error(str(e))
    if not math.isfinite(args.tau) or not 0 <= args.tau < 1:
        return _error(f"--tau {args.tau}: must be in [0, 1)")
    lake = lake_root(args.lake)
    try:
        con = connect(lake, sandbox=True)
    except FileNotFoundError as e:
        return _error(str(e))
    with con:
        known = set(fetch(con, "runs")["run"].to_pylist())
        missing = [r for r in runs if r not in known]
        if missing:
            return _error(
                f"--run {missing[0]}: no such run in {lake}; runs: {', '.join(sorted(known))}"
            )
        table = compare(con, runs, args.phase, args.scenario, args.tau, args.from_s)
    if table.num_rows == 0:
        return _error(
            f"--run {' --run '.join(runs)}: no episodes of {runs[0]} {args.phase} share a seed "
            "with the others' (or --scenario has none)"
        )
    if args.format == "table":
        policy = table["policy_a"][0].as_py()
        print(f"a = run {runs[0]}, phase {args.phase} (policy {policy}); b = each row's")
        if not args.all_columns:
            table = table.select([c for c in SHOWN if c in table.column_names])
        table = pa.table(
            {c: pc.round(v, 4) if pa.types.is_floating(v.type) else v
             for c, v in zip(table.column_names, table.columns, strict=True)}
        )  # fmt: skip
    emit(table, args.format, output, max_rows=max(table.num_rows, 1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
