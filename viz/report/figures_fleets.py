"""The AVs split by fleet, for a run whose profile declares more than one (`[[fleets]]`)."""

from __future__ import annotations

import html

import altair as alt

from viz.report.context import Context, Figure
from viz.report.style import PHASE_LABELS, PHASE_SCALE, fmt
from viz.sources import Missing


def fleet_split(ctx: Context) -> Figure | Missing:
    """Per scenario and fleet: the AVs' mean speed under DRL control and no control (bars), and
    a table of their speeds, lane changes and Pareto test (`fleet_speeds`,
    `fleet_lane_changes`, `fleet_pareto`)."""
    fleets = ctx.frame(
        "select fleet, policy, network, share from fleets where run = ? order by fleet_index",
        [ctx.run],
    )
    if fleets.height < 2:
        return Missing("fleets", f"run {ctx.run!r} has one fleet of AVs (no [[fleets]] split)")
    missing = ctx.need(phases=("eval", "baseline"))
    if missing:
        return missing
    speeds = ctx.frame(
        "select scenario, phase, fleet, n_avs, mean_speed_mps from fleet_speeds(from_s := ?) "
        "where run = ? and phase in ('eval', 'baseline') order by all",
        [ctx.loading_s, ctx.run],
    )
    order = fleets["fleet"].to_list()
    chart = (
        alt.Chart(ctx.data(speeds.with_columns(series=speeds["phase"].replace(PHASE_LABELS))))
        .mark_bar()
        .encode(
            x=alt.X("fleet:N", sort=order, title=None),
            xOffset=alt.XOffset("series:N", sort=list(PHASE_LABELS.values())),
            y=alt.Y("mean_speed_mps:Q", title="mean AV speed after loading [m/s]"),
            color=alt.Color("series:N", scale=PHASE_SCALE, title=None),
            tooltip=[
                alt.Tooltip("scenario:N"),
                alt.Tooltip("fleet:N"),
                alt.Tooltip("series:N", title="policy"),
                alt.Tooltip("mean_speed_mps:Q", format=".2f", title="speed [m/s]"),
                alt.Tooltip("n_avs:Q", title="AV-episodes"),
            ],
        )
        .properties(width=60 * len(order), height=200)
        .facet(column=alt.Column("scenario:N", title=None))
    )
    return Figure(
        "fleets",
        "AVs by fleet",
        "Each fleet's AVs after the "
        f"{ctx.loading_s:g} s loading period, under DRL control (each fleet by its own policy: "
        "a dqn fleet by its network) and under no control on the same seeds (the same vehicles "
        "in the same fleets). The table gives the mean speed, the lane changes per AV per "
        "episode and the Pareto test per fleet at τ = 0 in the equilibrium windows "
        "(`fleet_pareto`: the fleet's speed ratio against its baseline twins, and whether it and "
        "the HVs both keep theirs).",
        chart,
        _fleet_table(ctx, fleets),
    )


def _fleet_table(ctx: Context, fleets) -> str:
    speed = {
        (r["scenario"], r["phase"], r["fleet"]): r
        for r in ctx.frame(
            "select * from fleet_speeds(from_s := ?) where run = ?", [ctx.loading_s, ctx.run]
        ).iter_rows(named=True)
    }
    changes = {
        (r["scenario"], r["phase"], r["fleet"]): r
        for r in ctx.frame(
            "select * from fleet_lane_changes(from_s := ?) where run = ?",
            [ctx.loading_s, ctx.run],
        ).iter_rows(named=True)
    }
    pareto = {
        (r["scenario"], r["fleet"]): r
        for r in ctx.frame(
            "select * from fleet_pareto(taus := [0]) where run = ?", [ctx.run]
        ).iter_rows(named=True)
    }
    about = {r["fleet"]: r for r in fleets.iter_rows(named=True)}
    scenarios = sorted({s for s, _, _ in speed})
    rows = []
    for scenario in scenarios:
        for fleet, f in about.items():
            ev, bl = speed.get((scenario, "eval", fleet)), speed.get((scenario, "baseline", fleet))
            lc_ev = changes.get((scenario, "eval", fleet))
            lc_bl = changes.get((scenario, "baseline", fleet))
            p = pareto.get((scenario, fleet)) or {}
            policy = f["policy"] + (
                f" (network of {f['network']})" if f["network"] not in (None, fleet) else ""
            )
            cells = [
                html.escape(scenario),
                html.escape(fleet),
                html.escape(policy),
                fmt(f["share"]),
                fmt(ev["n_avs"] / lc_ev["n_episodes"]) if ev and lc_ev else "—",
                fmt(ev["mean_speed_mps"]) if ev else "—",
                fmt(bl["mean_speed_mps"]) if bl else "—",
                fmt(lc_ev["lane_changes_per_av"]) if lc_ev else "—",
                fmt(lc_bl["lane_changes_per_av"]) if lc_bl else "—",
                fmt(p.get("fleet_ratio")),
                fmt(p.get("pareto_efficient")),
            ]
            rows.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    return (
        "<table><thead><tr><th>scenario</th><th>fleet</th><th>policy</th><th>share</th>"
        "<th>AVs per episode</th><th>speed, DRL [m/s]</th><th>speed, no control [m/s]</th>"
        "<th>lane changes per AV, DRL</th><th>per AV, no control</th>"
        "<th>speed ratio in the equilibrium windows</th><th>Pareto-efficient (τ = 0)</th>"
        f"</tr></thead><tbody>{''.join(rows)}</tbody></table>"
    )
