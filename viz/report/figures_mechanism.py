"""Figures of the mechanism: lane-change behaviour and spatial organisation (paper, section 5)."""

from __future__ import annotations

import html

import altair as alt
import polars as pl

from queries.significance import lane_change_significance
from viz.report.context import Context, Figure
from viz.report.style import POLICY_LABELS, POLICY_SCALE, fmt, scenario_parts
from viz.sources import Missing

ALL_SCENARIOS = "all scenarios"
BAR_SLOT = 0.84  # the policies' bars together, of the unit slot of one lane-change count
CLASS_LABELS = {"ALL": "system", "HV": "HV", "AV": "AV"}
CLASS_ORDER = {c: i for i, c in enumerate(CLASS_LABELS)}


def lane_change_frequency(ctx: Context) -> Figure | Missing:
    """Distributions of lane changes per vehicle, DRL against no control (paper, Fig. "LC") and
    against the comparators keep and random, on the scenarios with eval episodes."""
    missing = ctx.need(phases=("eval", "baseline"))
    if missing:
        return missing
    freq = ctx.frame(
        "select scenario, phase, cls, lane_changes, count(*) as vehicles "
        "from lane_change_freq(from_s := ?) where run = ? "
        "and phase in ('eval', 'baseline', 'keep', 'random', 'seek') "
        "and scenario in (select scenario from episodes where run = ? and phase = 'eval') "
        "group by all order by all",
        [ctx.loading_s, ctx.run, ctx.run],
    )
    # the system panel: both classes together, as the paper's left panel
    system = freq.group_by("scenario", "phase", "lane_changes", maintain_order=True).agg(
        pl.col("vehicles").sum()
    )
    phases = [p for p in POLICY_LABELS if p in set(freq["phase"].to_list())]
    width = BAR_SLOT / len(phases)
    freq = pl.concat(
        [freq, system.with_columns(cls=pl.lit("ALL")).select(freq.columns)], how="vertical"
    ).with_columns(
        series=pl.col("phase").replace_strict(POLICY_LABELS),
        slot=pl.col("phase").replace_strict({p: i for i, p in enumerate(phases)}),
        panel=pl.col("cls").replace_strict(CLASS_LABELS),
        panel_order=pl.col("cls").replace_strict({c: i for i, c in enumerate(CLASS_LABELS)}),
    )
    scenarios = sorted(freq["scenario"].unique().to_list())
    pick = alt.param(
        name="lc_scenario",
        value=ALL_SCENARIOS,
        bind=alt.binding_select(options=[ALL_SCENARIOS, *scenarios], name="scenario "),
    )
    chart = (
        alt.Chart(ctx.data(freq))
        .transform_filter(f"lc_scenario == '{ALL_SCENARIOS}' || datum.scenario == lc_scenario")
        .transform_aggregate(
            vehicles="sum(vehicles)",
            groupby=["panel", "panel_order", "series", "slot", "lane_changes"],
        )
        .transform_joinaggregate(total="sum(vehicles)", groupby=["panel", "series"])
        .transform_calculate(share="datum.vehicles / datum.total")
        # a quantitative axis, one unit per count: a count no vehicle had is an empty slot, not
        # a skipped category; each policy's bar takes its part of the slot, DRL's the left one
        .transform_calculate(
            x0=f"datum.lane_changes - {BAR_SLOT / 2} + datum.slot * {width}",
            x1=f"datum.lane_changes - {BAR_SLOT / 2} + (datum.slot + 1) * {width}",
        )
        .mark_bar(opacity=0.85)
        .encode(
            x=alt.X(
                "x0:Q",
                title="lane changes per vehicle per episode",
                axis=alt.Axis(tickMinStep=1, format="d"),
                scale=alt.Scale(nice=False, padding=4),
            ),
            x2="x1:Q",
            y=alt.Y("share:Q", title="share of vehicles", stack=None, axis=alt.Axis(format="%")),
            y2=alt.datum(0),
            color=alt.Color("series:N", scale=POLICY_SCALE, title=None),
            tooltip=[
                alt.Tooltip("panel:N", title="class"),
                alt.Tooltip("series:N", title="policy"),
                alt.Tooltip("lane_changes:Q", title="lane changes"),
                alt.Tooltip("vehicles:Q", title="vehicle-episodes"),
                alt.Tooltip("share:Q", format=".1%"),
            ],
        )
        .properties(width=300, height=200)
        .facet(
            column=alt.Column("panel:N", title=None, sort=alt.SortField("panel_order")),
        )
        .add_params(pick)
    )
    table = _significance_table(ctx)
    return Figure(
        "lane_changes",
        "Lane-change frequency, DRL control against no control",
        "Distribution of lane changes per vehicle per episode after the "
        f"{ctx.loading_s:g} s loading period, for the system, HVs and AVs, under DRL control, "
        "no control (LC2013) and, where the run has them, the comparators keep (AVs never ask "
        "to change lane) and random, on the same seeds; pick a scenario or pool them. The table "
        "gives the mean per vehicle and the two-sided Mann–Whitney U test of DRL against each "
        "per class (vehicles of one episode interact, so the p-values are indicative).",
        chart,
        table,
    )


def _significance_table(ctx: Context) -> str:
    """Per scenario and class: lane changes per vehicle under each policy, and p of DRL
    against each (`lane_change_significance`, one test per reference phase)."""
    references = [p for p in ("baseline", "keep", "random", "seek") if ctx.phases.get(p)]
    tests = {
        ref: {
            (r["scenario"], r["cls"]): r
            for r in lane_change_significance(ctx.con, from_s=ctx.loading_s, against=ref)
            if r["run"] == ctx.run
        }
        for ref in references
    }
    keys = sorted(
        {k for per in tests.values() for k in per},
        key=lambda k: (k[0] != "ALL", k[0], CLASS_ORDER.get(k[1], 3)),
    )
    if not keys:
        return "<p class='missing'>No significance test: no class has both phases.</p>"
    rows = []
    for scenario, cls in keys:
        first = next(per[(scenario, cls)] for per in tests.values() if (scenario, cls) in per)
        cells = [
            "all (pooled)" if scenario == "ALL" else html.escape(scenario),
            CLASS_LABELS.get(cls, cls),
            f"{first['n_eval']}",
            fmt(first["mean_eval"]),
        ]
        for ref in references:
            r = tests[ref].get((scenario, cls))
            cells += (
                [fmt(r[f"mean_{ref}"]), fmt(r["p_value"], 3) + (" *" if r["significant"] else "")]
                if r
                else ["—", "—"]
            )
        rows.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    head = "".join(
        f"<th>mean, {html.escape(POLICY_LABELS[ref])}</th>"
        f"<th>p, DRL vs {html.escape(POLICY_LABELS[ref])}</th>"
        for ref in references
    )
    return (
        "<table><thead><tr><th>scenario</th><th>class</th><th>vehicle-episodes, DRL</th>"
        f"<th>mean, DRL</th>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"
        "<p class='note'>Means are lane changes per vehicle per episode after loading; "
        "* marks p &lt; 0.05 (two-sided Mann–Whitney U with tie correction).</p>"
    )


def spatial_organisation_gain(ctx: Context) -> Figure | Missing:
    """The gain of M_t under DRL over its baseline twin, over time (paper, Fig. "metric")."""
    missing = ctx.need(phases=("eval", "baseline"))
    if missing:
        return missing
    per_scenario = ctx.frame(
        "select scenario, t, list_avg(list(gain order by episode)) as gain, count(*) as episodes "
        "from spatial_org_gain() "
        "where run = ? and t >= ? group by all order by all",
        [ctx.run, ctx.loading_s],
    )
    summary = ctx.frame(
        "select t, n_scenarios, gain_mean, gain_std from spatial_org_gain_summary(from_s := ?) "
        "where run = ? order by t",
        [ctx.loading_s, ctx.run],
    )
    if per_scenario.is_empty():
        return Missing("spatial_org_gain", "no eval episode has a baseline twin (same seed)")
    summary = summary.with_columns(
        lo=pl.col("gain_mean") - pl.col("gain_std").fill_null(0),
        hi=pl.col("gain_mean") + pl.col("gain_std").fill_null(0),
    )
    parts = [scenario_parts(name) for name in per_scenario["scenario"]]
    per_scenario = per_scenario.with_columns(
        density=pl.Series([f"{d} veh/mile/lane" for d, _ in parts]),
        av_share=pl.Series([f"{a} % AV" for _, a in parts]),
    )
    scenarios = sorted(per_scenario["scenario"].unique().to_list())
    pick = alt.param(
        name="org_scenario",
        value=ALL_SCENARIOS,
        bind=alt.binding_select(options=[ALL_SCENARIOS, *scenarios], name="scenario "),
    )
    x = alt.X("t:Q", title="simulation time [s]")
    lines = (
        alt.Chart(ctx.data(per_scenario))
        .transform_filter(f"org_scenario == '{ALL_SCENARIOS}' || datum.scenario == org_scenario")
        .mark_line(strokeWidth=1.5)
        .encode(
            x=x,
            y=alt.Y("gain:Q", title="ΔM_t (DRL − no control)"),
            color=alt.Color("density:O", scale=alt.Scale(scheme="viridis"), title="density"),
            strokeDash=alt.StrokeDash("av_share:O", title="AV share"),
            detail="scenario:N",
            tooltip=[
                alt.Tooltip("scenario:N"),
                alt.Tooltip("t:Q", title="t [s]"),
                alt.Tooltip("gain:Q", title="ΔM_t", format=".4f"),
                alt.Tooltip("episodes:Q", title="eval episodes"),
            ],
        )
        .add_params(pick)
        .properties(width=460, height=260, title="(a) per scenario (mean over its episodes)")
    )
    band = alt.Chart(ctx.data(summary)).encode(x=x)
    aggregate = alt.layer(
        band.mark_area(opacity=0.25, color="#555555").encode(
            y=alt.Y("lo:Q", title="ΔM_t (DRL − no control)"), y2="hi:Q"
        ),
        band.mark_line(color="black").encode(
            y="gain_mean:Q",
            tooltip=[
                alt.Tooltip("t:Q", title="t [s]"),
                alt.Tooltip("gain_mean:Q", title="mean ΔM_t", format=".4f"),
                alt.Tooltip("gain_std:Q", title="std across scenarios", format=".4f"),
                alt.Tooltip("n_scenarios:Q", title="scenarios"),
            ],
        ),
    ).properties(width=460, height=260, title="(b) mean ± std across scenarios")
    overall = per_scenario.group_by("scenario").agg(pl.col("gain").mean())
    positive = int((overall["gain"] > 0).sum())
    return Figure(
        "spatial_org_gain",
        "Spatial organisation gain over time",
        "The spatial organisation metric M_t = 0.5 B_t + H_t under DRL control minus that of "
        "its no-control twin (same seed) at each step after the "
        f"{ctx.loading_s:g} s loading period: "
        f"(a) per scenario (pick one, or all), (b) mean ± standard deviation "
        f"across scenarios. {positive} of {len(overall)} scenarios gain on average.",
        alt.hconcat(lines, aggregate),
    )
