"""python -m queries summary --lake L --run R [--window equilibrium|loaded] [--json|--markdown]
python -m queries game --rho-hv X --rho-av Y [--lam L] [--json]   (densities in veh/mile/lane)"""

from __future__ import annotations

import argparse
import json
import sys

from lake.cli import OneLineParser, interruptible, usage
from queries import paper
from queries.game.model import V0_TREATMENTS, default_game
from queries.relations import fetch
from queries.summary import fmt, text_table


def _usage_error(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 2


def game_command(args: argparse.Namespace) -> int:
    if args.rho_hv < 0 or args.rho_av < 0 or args.rho_hv + args.rho_av <= 0:
        return _usage_error("--rho-hv and --rho-av: must be ≥ 0 veh/mile/lane, not both 0")
    if not 0.0 <= args.lam <= 1.0:
        return _usage_error(f"--lam {args.lam}: must be in [0, 1]")
    e = default_game(args.v0).solve(args.rho_hv, args.rho_av, args.lam).to_dict()
    if args.json:
        print(json.dumps(e, indent=2))
        return 0
    rows = [
        ("quantity", "value", "unit"),
        ("rho_hv (class 1)", fmt(e["rho_hv_vpm"], 2), "veh/mile/lane"),
        ("rho_av (class 2)", fmt(e["rho_av_vpm"], 2), "veh/mile/lane"),
        ("lambda (HV share of surplus)", fmt(e["lam"], 4), ""),
        ("u* (1-pipe speed)", fmt(e["u_star_mps"]), "m/s"),
        ("p1* (HV minimum road share)", fmt(e["p_hv_star"], 4), ""),
        ("p2* (AV minimum road share)", fmt(e["p_av_star"], 4), ""),
        ("s (cooperation surplus)", fmt(e["surplus"], 4), ""),
        ("regime", "2-pipe (CR)" if e["two_pipe"] else "1-pipe", ""),
        ("p1 (HV road share)", fmt(e["p_hv"], 4), ""),
        ("p2 (AV road share)", fmt(e["p_av"], 4), ""),
        ("u1 (HV payoff speed)", fmt(e["u_hv_mps"]), "m/s"),
        ("u2 (AV payoff speed)", fmt(e["u_av_mps"]), "m/s"),
        ("q1 (HV flow)", fmt(e["q_hv_vph_lane"], 1), "veh/h/lane"),
        ("q2 (AV flow)", fmt(e["q_av_vph_lane"], 1), "veh/h/lane"),
        ("q (total flow)", fmt(e["q_total_vph_lane"], 1), "veh/h/lane"),
        ("q 1-pipe (fully mixed)", fmt(e["q_one_pipe_vph_lane"], 1), "veh/h/lane"),
    ]
    print(text_table(rows))
    return 0


def summary_command(args: argparse.Namespace) -> int:
    import duckdb

    from lake.catalog import connect
    from lake.schema import lake_root
    from queries.summary import summarise

    lake = lake_root(args.lake)
    try:
        con = connect(lake)
    except FileNotFoundError as e:
        return _usage_error(str(e))
    with con:
        con.execute("set enable_progress_bar = false")  # the table or JSON is the whole output
        runs = sorted(fetch(con, "runs").column("run").to_pylist())
        run = args.run or (runs[0] if len(runs) == 1 else None)
        if run is None:
            return _usage_error(
                f"--run: the lake holds runs {', '.join(runs) or '(none)'}; pick one"
            )
        if run not in runs:
            return _usage_error(
                f"--run {run!r}: not in the lake; runs: {', '.join(runs) or '(none)'}"
            )
        if args.idm_run is not None and args.idm_run not in runs:
            return _usage_error(f"--idm-run {args.idm_run!r}: not in the lake")
        try:
            summary = summarise(
                con,
                run,
                window=args.window,
                v0=args.v0,
                idm_run=args.idm_run,
                surplus_level=args.surplus_level,
            )
        except duckdb.CatalogException as e:
            return _usage_error(
                f"the catalog lacks a relation ({str(e).splitlines()[0]}); "
                f"rebuild it: python -m ringlake catalog --lake {lake}"
            )
    if args.json:
        print(json.dumps(summary.to_json(), indent=2))
    elif args.markdown:
        print(summary.markdown(args.argv))
    else:
        print(summary.text(lake))
    return 0


def parser() -> OneLineParser:
    """The argument parser of `python -m queries` (`main` runs what it parses)."""
    parser = OneLineParser(prog="python -m queries", description="ringlake queries")
    sub = parser.add_subparsers(dest="command", required=True)

    summary = sub.add_parser(
        "summary",
        help="the game benchmark's headline figures for a run",
        **usage(
            """\
The paper's headline figures for a run, beside the paper's: the bargaining game's fit
(lambda, MAE), the DQN against keep, random and seek (`policy_check`), Pareto verdicts;
a table, or --json / --markdown.""",
            "ringlake summary --lake data/lake --run repro",
            "ringlake summary --run repro --json",
        ),
    )
    summary.add_argument("--lake", help="lake root (default: $RINGLAKE_LAKE or data/lake)")
    summary.add_argument("--run", help="run name (default: the lake's only run)")
    summary.add_argument(
        "--window",
        choices=("equilibrium", "loaded"),
        default="equilibrium",
        help="Edie cells in each episode's 600 s equilibrium window (default, as the paper) or "
        "every cell after the loading period",
    )
    summary.add_argument(
        "--v0", choices=V0_TREATMENTS, default="mean", help="v0 spread treatment (default mean)"
    )
    summary.add_argument(
        "--surplus-level",
        choices=("cell", "step"),
        default="cell",
        help="surplus regression points: per eval Edie cell (default) or per eval step",
    )
    summary.add_argument(
        "--idm-run", help="run whose single-class scenarios check u_i(k) (default: --run)"
    )
    form = summary.add_mutually_exclusive_group()
    form.add_argument("--json", action="store_true", help="one JSON object instead of a table")
    form.add_argument("--markdown", action="store_true", help="markdown tables, ringlake vs paper")
    summary.set_defaults(func=summary_command)

    game = sub.add_parser(
        "game",
        help="solve the bargaining game at one density pair",
        **usage(
            "Solve the bargaining game at one (HV, AV) density pair: each class's speed and\n"
            "the surplus split, from the model alone (no lake).",
            "python -m queries game --rho-hv 20 --rho-av 20",
        ),
    )
    game.add_argument("--rho-hv", type=float, required=True, help="HV density [veh/mile/lane]")
    game.add_argument("--rho-av", type=float, required=True, help="AV density [veh/mile/lane]")
    game.add_argument(
        "--lam", type=float, default=paper.LAMBDA, help=f"surplus split (default {paper.LAMBDA})"
    )
    game.add_argument(
        "--v0", choices=V0_TREATMENTS, default="mean", help="v0 spread treatment (default mean)"
    )
    game.add_argument("--json", action="store_true", help="one JSON object instead of a table")
    game.set_defaults(func=game_command)
    return parser


@interruptible
def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
