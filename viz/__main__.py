"""`python -m viz report | replay | columns`: the offline HTML report, Rerun replays, the column
dictionary."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from lake.catalog import connect
from lake.cli import OneLineParser, interruptible, usage
from lake.schema import PHASES, lake_root


def _bad_input(message: str) -> SystemExit:
    """One line on stderr, exit code 2 (raise it)."""
    print(f"error: {message}", file=sys.stderr)
    return SystemExit(2)


def _port(value: str) -> int:
    """A TCP port number for --web-port."""
    if not value.isdigit() or not 1 <= int(value) <= 65535:
        raise argparse.ArgumentTypeError(f"{value!r}: a port number from 1 to 65535")
    return int(value)


def _default_run(con, lake: Path) -> str:
    runs = [r for (r,) in con.execute("select run from runs order by run").fetchall()]
    if len(runs) != 1:
        listed = ", ".join(runs) or "none"
        raise _bad_input(f"viz: --run is needed: lake {lake} holds runs {listed}")
    return runs[0]


def _first_scenario(con, run: str, phase: str) -> str:
    row = con.execute(
        "select min(scenario) from episodes where run = ? and phase = ?", [run, phase]
    ).fetchone()
    if row is None or row[0] is None:
        raise _bad_input(f"viz: run {run!r} has no committed {phase} episodes; pass --phase")
    return row[0]


def cmd_replay(args: argparse.Namespace) -> int:
    from viz.replay import EpisodeKey, serve, write_replay

    lake = lake_root(args.lake)
    with connect(lake) as con:
        run = args.run or _default_run(con, lake)
        scenario = args.scenario or _first_scenario(con, run, args.phase)
        key = EpisodeKey(run, args.phase, scenario, args.episode)
        out = args.out or Path("reports") / "replays" / run / (
            f"{key.phase}-{key.scenario}-episode-{key.episode:05d}.rrd"
        )
        try:
            summary = write_replay(con, key, out, lake=lake)
        except LookupError as e:
            raise _bad_input(f"viz replay: {e}") from None
    size_mb = summary.path.stat().st_size / 1e6
    t0, t1 = summary.t_range_s
    print(
        f"replay: {key}: {summary.vehicles} vehicles x {summary.steps} steps "
        f"(t = {t0:g}..{t1:g} s) -> {summary.path} ({size_mb:.1f} MB) in {summary.wall_s:.1f} s"
    )
    if summary.q_agreement is not None:
        print(
            f"  Q-values from the episode's checkpoint: the greedy action is the recorded one in "
            f"{100 * summary.q_agreement:.2f} % of the AVs' decisions"
        )
    for missing in summary.pending:
        print(f"  pending: {missing}")
    if args.serve:
        print(f"serving the web viewer at http://127.0.0.1:{args.web_port} (Ctrl-C stops)")
        try:
            serve(summary.path, args.web_port)
        except RuntimeError as e:
            raise SystemExit(f"viz replay --serve: {e}") from None
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from viz.report import write_report

    lake = lake_root(args.lake)
    start = time.perf_counter()
    with connect(lake) as con:
        run = args.run or _default_run(con, lake)
        try:
            report = write_report(
                con,
                run,
                Path(args.out),
                png=args.png,
                idm_run=args.idm_run,
                episode=args.episode,
                window=args.window,
            )
        except LookupError as e:
            raise _bad_input(f"viz report: {e}") from None
    page_mb = report.index.stat().st_size / 1e6
    figures_mb = sum(p.stat().st_size for p in report.files if p != report.index) / 1e6
    print(
        f"report: run {run}: {len(report.drawn)} figure(s) drawn, {len(report.missing)} missing -> "
        f"{report.index} ({page_mb:.1f} MB; figures/ {figures_mb:.1f} MB) in "
        f"{time.perf_counter() - start:.1f} s"
    )
    for name, why in report.missing:
        print(f"  missing: {name}: {why}")
    return 0


def cmd_columns(args: argparse.Namespace) -> int:
    from viz.columns import markdown

    sys.stdout.write(markdown())
    return 0


def parser() -> OneLineParser:
    """The argument parser of `python -m viz` (`main` runs what it parses)."""
    parser = OneLineParser(prog="python -m viz", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    report = sub.add_parser(
        "report",
        help="one offline HTML report per run",
        **usage(
            "One offline HTML report per run, <out>/<run>/index.html: every figure, drawn from\n"
            "the catalog's relations (--png: each also as PNG and SVG).",
            "ringlake report --lake data/lake --run repro --png",
        ),
    )
    report.add_argument("--lake", help="lake root (default $RINGLAKE_LAKE, else data/lake)")
    report.add_argument("--run", help="run name (default: the lake's only run)")
    report.add_argument(
        "--out", default="reports", help="folder; writes <out>/<run>/index.html (default reports)"
    )
    report.add_argument(
        "--png", action="store_true", help="also each figure as a PNG (2x scale) and an SVG"
    )
    report.add_argument(
        "--idm-run",
        help="run with single-class rings for the IDM figure (e.g. `idm`; default: --run)",
    )
    report.add_argument(
        "--episode",
        help="the time-space diagram's episode as SCENARIO/EPISODE, e.g. d70_av75/0 "
        "(default: the first eval episode)",
    )
    report.add_argument(
        "--window",
        choices=("equilibrium", "loaded"),
        default="equilibrium",
        help="Edie cells of the game figures and the headline: each episode's 600 s equilibrium "
        "window (default, as the paper and `queries summary`) or every cell after loading",
    )
    report.set_defaults(func=cmd_report)

    replay = sub.add_parser(
        "replay",
        help="one episode as a Rerun .rrd recording",
        **usage(
            "One committed episode as a Rerun recording (.rrd) of the ring and every vehicle\n"
            "every step, to open with `rerun FILE` (docs/replay.md says what it holds).",
            "ringlake replay --lake data/lake --run repro --scenario d70_av75 --episode 0",
        ),
    )
    replay.add_argument("--lake", help="lake root (default $RINGLAKE_LAKE, else data/lake)")
    replay.add_argument("--run", help="run name (default: the lake's only run)")
    replay.add_argument(
        "--phase", default="eval", choices=PHASES, help=f"{', '.join(PHASES)} (default eval)"
    )
    replay.add_argument("--scenario", help="e.g. d40_av75 (default: the phase's first scenario)")
    replay.add_argument("--episode", type=int, default=0, help="episode number (default 0)")
    replay.add_argument("--out", type=Path, help="the .rrd file (default under reports/replays/)")
    replay.add_argument(
        "--serve", action="store_true", help="then host Rerun's web viewer with it, on this machine"
    )
    replay.add_argument("--web-port", type=_port, default=9090, help="web viewer port for --serve")
    replay.set_defaults(func=cmd_replay)

    columns = sub.add_parser(
        "columns",
        help="the column dictionary as Markdown (docs/columns.md)",
        **usage(
            "The column dictionary as Markdown: every column of the lake and every relation of\n"
            "the catalog, with its parameters and columns (docs/columns.md is its output).",
            "python -m viz columns > docs/columns.md",
        ),
    )
    columns.set_defaults(func=cmd_columns)
    return parser


@interruptible
def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except FileNotFoundError as e:  # no catalog: say how to build one
        raise _bad_input(f"viz {args.command}: {e}") from None


if __name__ == "__main__":
    sys.exit(main())
