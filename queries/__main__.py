"""python -m queries summary --lake L --run R [--window equilibrium|loaded] [--json|--markdown]
python -m queries game --rho-hv X --rho-av Y [--lam L] [--json]   (densities in veh/mile/lane)"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from typing import Any

from lake.cli import OneLineParser, interruptible
from queries import paper
from queries.game.model import V0_TREATMENTS, default_game
from queries.relations import fetch


def _usage_error(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 2


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.{digits}g}" if abs(value) < 1e-3 and value != 0 else f"{value:,.{digits}f}"
    return str(value)


def _table(rows: list[tuple[str, ...]]) -> str:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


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
        ("rho_hv (class 1)", _fmt(e["rho_hv_vpm"], 2), "veh/mile/lane"),
        ("rho_av (class 2)", _fmt(e["rho_av_vpm"], 2), "veh/mile/lane"),
        ("lambda (HV share of surplus)", _fmt(e["lam"], 4), ""),
        ("u* (1-pipe speed)", _fmt(e["u_star_mps"]), "m/s"),
        ("p1* (HV minimum road share)", _fmt(e["p_hv_star"], 4), ""),
        ("p2* (AV minimum road share)", _fmt(e["p_av_star"], 4), ""),
        ("s (cooperation surplus)", _fmt(e["surplus"], 4), ""),
        ("regime", "2-pipe (CR)" if e["two_pipe"] else "1-pipe", ""),
        ("p1 (HV road share)", _fmt(e["p_hv"], 4), ""),
        ("p2 (AV road share)", _fmt(e["p_av"], 4), ""),
        ("u1 (HV payoff speed)", _fmt(e["u_hv_mps"]), "m/s"),
        ("u2 (AV payoff speed)", _fmt(e["u_av_mps"]), "m/s"),
        ("q1 (HV flow)", _fmt(e["q_hv_vph_lane"], 1), "veh/h/lane"),
        ("q2 (AV flow)", _fmt(e["q_av_vph_lane"], 1), "veh/h/lane"),
        ("q (total flow)", _fmt(e["q_total_vph_lane"], 1), "veh/h/lane"),
        ("q 1-pipe (fully mixed)", _fmt(e["q_one_pipe_vph_lane"], 1), "veh/h/lane"),
    ]
    print(_table(rows))
    return 0


def _pct(value: Any) -> str:
    return "-" if value is None else f"{100 * value:.0f} %"


def _agrees(value: bool | None) -> str:
    return "-" if value is None else "yes" if value else "NO"


def _summary_rows(s: dict[str, Any]) -> list[tuple[str, ...]]:
    """The run's figures beside the paper's; `agrees` applies the rule in `AGREEMENT`."""
    paper = s["paper"]
    rows = [("figure", "ringlake", "paper", "unit", "agrees")]
    rows.append(("policy check: DQN vs keep and random", s["policy_check"]["status"], "-", "", "-"))
    p = s["pareto"]
    both = p["min_tau"]["both"] if p["established"] else None
    rows.append(
        (
            f"Pareto verdict ({p['n_judged']} of {p['n_scenarios']} scenarios judged)",
            p["verdict"].split(":")[0],
            f"established at τ = {_pct(paper['pareto_min_tau']['both'])}",
            "",
            _agrees(both is not None and both <= paper["pareto_min_tau"]["both"]),
        )
    )
    for key in ("HV", "AV", "both"):
        ours = p["min_tau"][key] if p["established"] or key != "both" else None
        rows.append(
            (
                f"smallest τ: {key if key != 'both' else 'both classes'} Pareto-efficient in "
                "every scenario",
                _pct(ours),
                _pct(paper["pareto_min_tau"].get(key)),
                "% below no-control speed",
                _agrees(ours is not None and ours <= paper["pareto_min_tau"][key]),
            )
        )
    fit = s["lambda"] or {}
    lam = _fmt(fit.get("lam"), 4)
    if fit.get("note"):
        lam += f" ({fit['note']})"
    rows.append(
        (
            "lambda* (HVs' share of the surplus), game model fit",
            lam,
            _fmt(paper["lambda"], 4),
            "fraction",
            _agrees(
                None
                if fit.get("lam") is None
                else abs(fit["lam"] - paper["lambda"]) <= 0.1 and not fit.get("note")
            ),
        )
    )
    rows.append(
        ("lambda fit: loss L(lambda*)", _fmt(fit.get("loss")), "-", fit.get("loss_unit", ""), "-")
    )
    for key, name, i in (("hv", "HV", 0), ("av", "AV", 1), ("weighted", "weighted", 2)):
        mae = fit.get(f"mae_{key}_mph")
        rows.append(
            (
                f"MAE {name} speed, game model at lambda* vs simulation",
                _fmt(mae, 2),
                _fmt(paper["mae"][i], 2),
                f"{paper['mae_unit']} (ours: {_fmt(fit.get(f'mae_{key}_mps'), 2)} m/s)",
                _agrees(None if mae is None else mae <= paper["mae"][i]),
            )
        )
    rows.append(("density pairs fitted", _fmt(fit.get("pairs")), "-", "pairs", "-"))
    gains, bounds = s["max_flow_gain_vph_lane"], s.get("segregation_bound_vph_lane", {})
    for share in sorted(set(gains) | set(bounds), key=int):
        g = gains.get(share)
        if g is not None:
            rows.append(
                (
                    f"max-flow gain {share}% AV, simulated DRL - no control (binned / raw)",
                    f"{_fmt(g['sim_binned'], 0)} / {_fmt(g['sim_raw'], 0)}",
                    _fmt(g["paper"], 0),
                    "veh/h/lane",
                    _agrees(None if g["sim_binned"] is None else g["sim_binned"] >= g["paper"] / 2),
                )
            )
            rows.append(
                (
                    f"  game model's max CR - max 1-pipe flow, {share}% AV",
                    _fmt(g["model"], 0),
                    "-",
                    "veh/h/lane",
                    "-",
                )
            )
        if share in bounds:
            rows += _bound_rows(share, bounds[share])
    for name, r, ref in (
        ("per " + s["surplus_level"], s["surplus_vs_gain"], paper["surplus_vs_gain"]),
        ("per episode", s["surplus_vs_gain_episodes"], {}),
    ):
        r = r or {}
        for key, unit in (
            ("slope", "% surplus per unit gain"),
            ("intercept", "% surplus"),
            ("p_value", "probability" + (" (see caveat)" if name != "per episode" else "")),
            ("r", "Pearson r"),
            ("n", "points"),
        ):
            agrees = None
            if key == "slope" and r.get("slope") is not None:
                agrees = r["slope"] > 0 and (r.get("p_value") or 1.0) < 0.05
            rows.append(
                (
                    f"surplus ~ spatial gain, {name}: {key}",
                    _fmt(r.get(key)),
                    _fmt(ref.get(key)),
                    unit,
                    _agrees(agrees),
                )
            )
    pooled = {r["cls"]: r for r in s["lane_changes"] if r["scenario"] == "ALL"}
    for cls, fewer in (("AV", True), ("HV", False)):
        r = pooled.get(cls)
        rows.append(
            (
                f"lane changes per {cls} per episode, DRL / no control (Mann-Whitney p)",
                "-"
                if r is None
                else f"{r['mean_eval']:.2f} / {r['mean_baseline']:.2f} (p = {_fmt(r['p_value'])})",
                paper["lane_changes"][cls],
                "changes per vehicle per episode after loading",
                _agrees(
                    None
                    if r is None
                    else r["significant"] and (r["mean_eval"] < r["mean_baseline"]) == fewer
                ),
            )
        )
    for c in s["idm_check"]:
        rows.append(
            (
                f"IDM u(k) vs single-class cells, {c['cls']} MAE",
                _fmt(c["mae_mps"]),
                "-",
                "m/s",
                "-",
            )
        )
    return rows


def _bound_rows(share: str, b: dict[str, Any]) -> list[tuple[str, ...]]:
    """The segregation bound at one AV share, beside the paper's gain, and the fraction of that
    gain it allows; "not measured: ..." where the run cannot form it."""
    bound = b["bound"]
    value = b["not_measured"] if bound is None else _fmt(bound, 0)
    if bound is not None and b.get("at_edge"):
        value += " (at the edge of the measured range)"
    return [
        (
            f"  segregation bound {share}% AV: perfect segregation − no control, from the "
            f"single-class rings (model of the lanes: {b['model_of_the_lanes']})",
            value,
            _fmt(b["paper"], 0),
            "veh/h/lane",
            "-",
        ),
        (
            f"  share of the paper's gain this ring allows at all, {share}% AV: segregation "
            "bound / paper's gain",
            _fraction(b),
            "-",
            "fraction of the paper's gain",
            "-",
        ),
    ]


def _fraction(b: dict[str, Any]) -> str:
    """bound / the paper's gain, as a percentage; a bound ≤ 0 allows no gain at all."""
    if b["fraction_of_paper"] is None:
        return "-"
    text = _pct(b["fraction_of_paper"])
    return text + (
        " (none: segregation's maximum is not above no control's)" if b["bound"] <= 0 else ""
    )


def _bound_notes(s: dict[str, Any]) -> list[str]:
    """Where each segregation bound's maximum lies, and what it is."""
    out = []
    for share, b in s.get("segregation_bound_vph_lane", {}).items():
        if b["bound"] is None:
            continue
        edge = (
            f"; at the edge of the measured range: the {b['at_edge']} at their densest measured "
            "point (the diagram is not extrapolated beyond it; the maximum may lie further)"
            if b.get("at_edge")
            else ""
        )
        out.append(
            f"segregation bound {share}% AV: {_fmt(b['segregated_max_vph_lane'], 0)} veh/h/lane "
            f"with the AVs in {b['lanes_av']} of {b['lanes']} lanes at "
            f"{_fmt(b['av_density_vpm'], 1)} and the HVs at {_fmt(b['hv_density_vpm'], 1)} "
            f"veh/mile/lane (mean {_fmt(b['density_vpm'], 1)}), less the "
            f"{b['baseline_is']} {_fmt(b['baseline_max_vph_lane'], 0)}{edge}; {b['is']}"
        )
    return out


AGREEMENT = (
    "agrees: the Pareto verdict and smallest τ when ringlake's τ is at most the paper's; λ* when "
    "within 0.1 of the paper's and not on a bound; an MAE when at most the paper's; a max-flow "
    "gain when at least half the paper's; the surplus slope when positive with p < 0.05; lane "
    "changes when the difference goes the paper's way with p < 0.05"
)


def _diff(values: dict[str, Any], name: str) -> str:
    """`name`_diff ± its paired standard error, as 'd ± se'."""
    d, se = values.get(f"{name}_diff"), values.get(f"{name}_diff_se")
    if d is None:
        return "-"
    return f"{d:+,.0f}" + (f" ± {se:,.0f}" if se is not None else "")


def _split(groups: dict[str, Any]) -> str:
    """The gain on keep of the movers / the stayers: 'n; du; dr' each, '-' for an empty group."""

    def one(g: dict[str, Any] | None) -> str:
        if g is None:
            return "-"
        return (
            f"{g['avs_per_episode']:.1f}; {g['speed_diff_mps']:+.2f}; "
            f"{g['reward_diff_per_episode']:+,.0f}"
        )

    return "-" if not groups else f"{one(groups.get('movers'))} / {one(groups.get('stayers'))}"


def _scenario_rows(s: dict[str, Any]) -> list[tuple[str, ...]]:
    from queries.game.headline import POLICY_WORDS

    rows = [
        (
            "scenario",
            "eval episodes at equilibrium",
            "AV / HV speed DRL/no control",
            "smallest τ HV / AV / both",
            "eval cells (lambda fit)",
            "policy check",
            "AV reward DQN - keep / DQN - random / DQN - seek (± se)",
            "DQN - keep: AVs that changed lane / the others (AVs; m/s; reward)",
            "LC per AV / HV, DRL (no control)",
            "training curve flat at the end (episode)",
        )
    ]
    cells = s["cells_per_scenario"]
    policy = {p["scenario"]: p for p in s["policy_check"]["scenarios"]}
    lane = {(r["scenario"], r["cls"]): r for r in s["lane_changes"]}
    flat = {c["scenario"]: c for c in s["convergence"]}
    split = s.get("gain_split", {})
    for p in s["pareto"]["scenarios"]:
        sc = p["scenario"]
        c = policy.get(sc, {})
        check = POLICY_WORDS[c.get("status", "not checked")].split(":")[0]
        values = c.get("values", {})
        lc = " / ".join(
            "-"
            if (r := lane.get((sc, cls))) is None
            else f"{r['mean_eval']:.2f} ({r['mean_baseline']:.2f})"
            for cls in ("AV", "HV")
        )
        conv = flat.get(sc)
        rows.append(
            (
                sc,
                f"{p['judged_episodes']} of {p['eval_episodes']}",
                f"{_fmt(p['av_ratio'])} / {_fmt(p['hv_ratio'])}" if p["judged"] else "not judged",
                " / ".join(_pct(p["min_tau"][k]) for k in ("HV", "AV", "both"))
                if p["judged"]
                else "not judged",
                _fmt(cells["eval"].get(sc, 0)),
                check,
                f"{_diff(values, 'keep')} / {_diff(values, 'random')} / {_diff(values, 'seek')}",
                _split(split.get(sc, {})),
                lc,
                "-"
                if conv is None
                else (
                    f"yes ({conv['converged_at']} of {conv['episodes']})"
                    if conv["flat_at_end"]
                    else f"no (last/previous {_fmt(conv['end_ratio'])})"
                ),
            )
        )
    return rows


def _notes(s: dict[str, Any]) -> list[str]:
    out = [f"window {s['window']}: {s['window_is']}"]
    fit = s["lambda"]
    if fit:
        curve = ", ".join(
            f"{lam:.1f}: {_fmt(loss, 1)}"
            for lam, loss in fit["loss_curve"]
            if abs(lam * 10 - round(lam * 10)) < 1e-9
        )
        out.append(f"lambda loss curve L(lambda) [{fit['loss_unit']}], {fit['loss_is']}: {curve}")
    fitted = [sc for sc, n in s["cells_per_scenario"]["eval"].items() if n]
    left = [sc for sc, n in s["cells_per_scenario"]["eval"].items() if not n]
    out.append(
        "lambda fit from the eval cells of: "
        + (", ".join(fitted) or "no scenario")
        + (f"; no eval cells in the window: {', '.join(left)}" if left else "")
    )
    for share, g in s["max_flow_gain_vph_lane"].items():
        if g["scenarios"]["eval"] != g["scenarios"]["baseline"]:
            out.append(
                f"max-flow gain {share}% AV compares DRL cells of "
                f"{', '.join(g['scenarios']['eval']) or 'none'} with no-control cells of "
                f"{', '.join(g['scenarios']['baseline']) or 'none'}"
            )
    out += _bound_notes(s)
    if s["surplus_vs_gain"]:
        out.append(f"surplus regression per {s['surplus_level']}: {s['surplus_vs_gain']['caveat']}")
    out.append(
        "the paper's MAEs carry no unit in its text; every speed it states is in mph, so they "
        "are read as mph"
    )
    out.append(AGREEMENT)
    out.append(
        "policy check: the mean AV reward per episode of the greedy DQN against keep and random "
        "on the same evaluation seeds; ± is the standard error of the per-seed paired "
        "differences; the check fails where the DQN earns no more than either"
    )
    out.append(
        "DQN - keep split: each AV of an eval episode against the same vehicle in the keep twin "
        "(same seed): the AVs the DQN made change lane at least once after loading, then the "
        "others; AVs per episode; their mean speed difference [m/s]; their reward difference "
        "per episode (the two add up to DQN - keep): `policy_gain_split()`"
    )
    if s["convergence"]:
        c = s["convergence"][0]
        out.append(
            "training curve flat: the mean total AV reward of the last "
            f"{c['window_episodes']} training episodes (10 % after the warm-up) within 2 % of "
            "the previous ones'; (episode) is the first from which it stays flat. A flat curve "
            "says training stopped changing, not that it learned: the policy check judges that"
        )
    return out


def _markdown(rows: list[tuple[str, ...]]) -> str:
    def cell(text: str) -> str:
        return text.replace("|", "\\|")

    lines = ["| " + " | ".join(cell(c) for c in rows[0]) + " |"]
    lines.append("|" + "|".join("---" for _ in rows[0]) + "|")
    lines += ["| " + " | ".join(cell(c) for c in r) + " |" for r in rows[1:]]
    return "\n".join(lines)


def summary_command(args: argparse.Namespace) -> int:
    import duckdb

    from lake.catalog import connect
    from lake.schema import lake_root
    from queries.game.headline import benchmark, headline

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
            b = benchmark(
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
        s = headline(b)
        version = fetch(con, "runs", run=run).column("code_version").to_pylist()[0]
    failed = s["policy_check"]["status"] == "failed"
    if args.json:
        print(json.dumps(s, indent=2))
    elif args.markdown:
        command = "python -m queries " + shlex.join(args.argv)
        print(
            f"**{s['policy_check']['line']}**\n"
            if failed
            else f"Policy check: {s['policy_check']['line']}.\n"
        )
        seek = s["policy_check"]["seek_line"]
        print(f"{seek[0].upper()}{seek[1:]}.\n")
        print(f"Pareto verdict: {s['pareto']['verdict']}.\n")
        print(
            f"ringlake run `{run}` (code {version}, window {s['window']}) beside the paper"
            + f"; generated by `{command}`"
            + ".\n"
        )
        print(_markdown(_summary_rows(s)))
        print()
        print(_markdown(_scenario_rows(s)))
        print()
        print("\n".join(f"- {n}" for n in _notes(s)))
    else:
        # a failed training leads: its line is the first of the output
        print(s["policy_check"]["line"] if failed else f"policy check: {s['policy_check']['line']}")
        print(s["policy_check"]["seek_line"])
        print(f"Pareto verdict: {s['pareto']['verdict']}")
        print(
            f"run {run} (code {version}), lake {lake}, window {s['window']}, v0 {s['v0']}, "
            f"surplus points per {s['surplus_level']}, cells {s['cells']}"
        )
        print(_table(_summary_rows(s)))
        print()
        print(_table(_scenario_rows(s)))
        print()
        print("\n".join(f"- {n}" for n in _notes(s)))
    return 0


@interruptible
def main(argv: list[str] | None = None) -> int:
    parser = OneLineParser(prog="python -m queries", description="ringlake queries")
    sub = parser.add_subparsers(dest="command", required=True)

    summary = sub.add_parser("summary", help="the game benchmark's headline figures for a run")
    summary.add_argument("--lake", help="lake root (default: $RINGLAKE_LAKE or data/lake)")
    summary.add_argument("--run", help="run name (default: the lake's only run)")
    summary.add_argument(
        "--window",
        choices=("equilibrium", "loaded"),
        default="equilibrium",
        help="Edie cells in each episode's 600 s equilibrium window (default, as the paper) or "
        "every cell after the loading period",
    )
    summary.add_argument("--v0", choices=V0_TREATMENTS, default="mean", help="v0 spread treatment")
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

    game = sub.add_parser("game", help="solve the bargaining game at one density pair")
    game.add_argument("--rho-hv", type=float, required=True, help="HV density [veh/mile/lane]")
    game.add_argument("--rho-av", type=float, required=True, help="AV density [veh/mile/lane]")
    game.add_argument(
        "--lam", type=float, default=paper.LAMBDA, help=f"surplus split (default {paper.LAMBDA})"
    )
    game.add_argument("--v0", choices=V0_TREATMENTS, default="mean", help="v0 spread treatment")
    game.add_argument("--json", action="store_true", help="one JSON object instead of a table")
    game.set_defaults(func=game_command)

    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
