"""Figures comparing the DRL results with the bargaining game (paper, section 4.2 and 5.4).

Every table here comes from `queries.benchmark` (fed by the lake's SQL relations); the model's
curves are evaluated with the run's own `Game`. Nothing is fitted or measured here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import altair as alt
import numpy as np
import polars as pl

from queries import paper
from queries.game.compare import idm_check_by_density
from queries.game.headline import (
    CELL_CAVEAT,
    LOSS_UNIT,
    av_percent,
    episode_regression,
    lambda_flags,
)
from queries.units import MPS_PER_MPH
from viz.report.context import Context, Figure
from viz.report.style import (
    AV_COLOR,
    BASELINE_COLOR,
    DENSITY_TITLE,
    DRL_COLOR,
    FLOW_TITLE,
    HV_COLOR,
    PHASE_LABELS,
    SPEED_TITLE,
    WARN_COLOR,
    fmt,
    scenario_parts,
    thin,
)
from viz.sources import Missing

# the marker of the segregation bound on the fundamental diagrams (from the single-class rings)
SEGREGATED_TITLE = "perfect segregation's maximum flow [veh/h/lane]"

# --------------------------------------------------------------------------------------------
# Heatmaps on the (ρ_HV, ρ_AV) grid


@dataclass(frozen=True)
class Panel:
    """One heatmap pair: a simulated column beside the model's, in one unit."""

    title: str
    sim: str
    sim_label: str
    model: str
    model_label: str
    unit: str
    speed: bool  # m/s columns, shown in mph

    @property
    def factor(self) -> float:
        return 1.0 / MPS_PER_MPH if self.speed else 1.0


def _panel_rows(table: pl.DataFrame, panel: Panel) -> pl.DataFrame:
    """Long rows (source, ρ_HV, ρ_AV, value) of a panel, on the pairs the simulation has."""
    keep = table.filter(pl.col(panel.sim).is_not_null() & pl.col(panel.sim).is_not_nan())
    count = "n_cells_baseline" if panel.sim.startswith("sim_u_star") else "n_cells_drl"
    frames = []
    for column, label in ((panel.sim, panel.sim_label), (panel.model, panel.model_label)):
        frames.append(
            keep.select(
                pl.lit(label).alias("source"),
                "rho_hv",
                "rho_av",
                (pl.col(column) * panel.factor).alias("value"),
                pl.col(count).cast(pl.Int64).alias("n_cells"),
            )
        )
    return pl.concat(frames)


def _heatmap(ctx: Context, table: pl.DataFrame, panel: Panel, diverging: bool) -> alt.FacetChart:
    long = _panel_rows(table, panel)
    scale = alt.Scale(scheme="redblue", domainMid=0) if diverging else alt.Scale(scheme="viridis")
    chart = (
        alt.Chart(ctx.data(long))
        .transform_calculate(
            x0="datum.rho_av - 0.5",
            x1="datum.rho_av + 0.5",
            y0="datum.rho_hv - 0.5",
            y1="datum.rho_hv + 0.5",
        )  # fmt: skip
        .mark_rect()
        .encode(
            x=alt.X("x0:Q", title="AV density ρ_AV [veh/mile/lane]"),
            x2="x1:Q",
            y=alt.Y("y0:Q", title="HV density ρ_HV [veh/mile/lane]"),
            y2="y1:Q",
            color=alt.Color("value:Q", scale=scale, title=panel.unit),
            tooltip=[
                alt.Tooltip("source:N"),
                alt.Tooltip("rho_hv:Q", title="ρ_HV [veh/mile/lane]"),
                alt.Tooltip("rho_av:Q", title="ρ_AV [veh/mile/lane]"),
                alt.Tooltip("value:Q", title=panel.unit, format=".3f"),
                alt.Tooltip("n_cells:Q", title="Edie cells at the pair"),
            ],
        )
        .properties(width=240, height=200)
        .facet(
            column=alt.Column(
                "source:N", title=panel.title, sort=[panel.sim_label, panel.model_label]
            )
        )
    )
    return chart


def _heatmaps(
    ctx: Context,
    key: str,
    title: str,
    caption: str,
    table: pl.DataFrame,
    panels: list[Panel],
    diverging: bool,
) -> Figure | Missing:
    drawn = [p for p in panels if table[p.sim].is_not_null().any()]
    if not drawn:
        return Missing(key, "no density pair has simulated values")
    chart = alt.vconcat(*(_heatmap(ctx, table, p, diverging) for p in drawn)).resolve_scale(
        color="independent"
    )
    return Figure(key, title, caption, chart)


def first_order(ctx: Context) -> Figure | Missing:
    b = ctx.benchmark
    if isinstance(b, Missing):
        return b
    drl, model = "simulation (DRL)", "the game model (λ*)"
    panels = [
        Panel("(a) 1-pipe speed", "sim_u_star_mps", "simulation (no control)",
              "model_u_star_mps", "the game model: u*", SPEED_TITLE, True),
        Panel("(b) HV speed", "sim_u_hv_mps", drl, "model_u_hv_mps", model, SPEED_TITLE, True),
        Panel("(c) AV speed", "sim_u_av_mps", drl, "model_u_av_mps", model, SPEED_TITLE, True),
        Panel("(d) HV flow", "sim_q_hv_vph_lane", drl, "model_q_hv_vph_lane", model,
              FLOW_TITLE, False),
        Panel("(e) AV flow", "sim_q_av_vph_lane", drl, "model_q_av_vph_lane", model,
              FLOW_TITLE, False),
        Panel("(f) total flow", "sim_q_total_vph_lane", drl, "model_q_total_vph_lane", model,
              FLOW_TITLE, False),
    ]  # fmt: skip
    lam = b.fit.lam if b.fit is not None else paper.LAMBDA
    return _heatmaps(
        ctx,
        "first_order",
        "First-order comparison with the game",
        "On the grid of rounded class densities of the Edie cells: the simulation (left; the "
        "mean over the cells at the pair) beside the benchmark game (right) at λ = "
        f"{fmt(lam, 4)}, on the pairs the simulation visits. (a) compares the no-control "
        "all-vehicle speed with the 1-pipe speed u*; (b)-(f) DRL control with the game's "
        "Pareto-efficient equilibrium. Flows are density × speed.",
        b.first_order,
        panels,
        diverging=False,
    )


def second_order_differences(ctx: Context) -> Figure | Missing:
    b = ctx.benchmark
    if isinstance(b, Missing):
        return b
    drl, model = "simulation (DRL)", "the game model (λ*)"
    panels = [
        Panel("(a) HV − AV speed", "sim_du_hv_av_mps", drl, "model_du_hv_av_mps", model,
              "HV − AV speed [mph]", True),
        Panel("(b) HV − AV flow", "sim_dq_hv_av_vph_lane", drl, "model_dq_hv_av_vph_lane",
              model, "HV − AV flow [veh/h/lane]", False),
    ]  # fmt: skip
    return _heatmaps(
        ctx,
        "second_order_differences",
        "Second-order comparison: HV − AV differences",
        "Speed and flow of HVs minus those of AVs per density pair, DRL control (left) beside "
        "the game (right).",
        b.second_order,
        panels,
        diverging=True,
    )


def second_order_improvements(ctx: Context) -> Figure | Missing:
    b = ctx.benchmark
    if isinstance(b, Missing):
        return b
    drl, model = "simulation (DRL − no control)", "the game model (2-pipe − 1-pipe)"
    panels = [
        Panel("(a) HV speed improvement", "sim_speed_gain_hv_mps", drl,
              "model_speed_gain_hv_mps", model, "speed gain [mph]", True),
        Panel("(b) AV speed improvement", "sim_speed_gain_av_mps", drl,
              "model_speed_gain_av_mps", model, "speed gain [mph]", True),
        Panel("(c) HV flow improvement", "sim_flow_gain_hv_vph_lane", drl,
              "model_flow_gain_hv_vph_lane", model, "flow gain [veh/h/lane]", False),
        Panel("(d) AV flow improvement", "sim_flow_gain_av_vph_lane", drl,
              "model_flow_gain_av_vph_lane", model, "flow gain [veh/h/lane]", False),
        Panel("(e) total flow improvement", "sim_flow_gain_vph_lane", drl,
              "model_flow_gain_vph_lane", model, "flow gain [veh/h/lane]", False),
    ]  # fmt: skip
    return _heatmaps(
        ctx,
        "second_order_improvements",
        "Second-order comparison: improvements over the fully mixed regime",
        "Speed and flow improvements per density pair: the simulation's DRL control minus no "
        "control at the pair (left) beside the game's 2-pipe minus 1-pipe equilibrium (right). "
        "Blue is a gain, red a loss.",
        b.second_order,
        panels,
        diverging=True,
    )


# --------------------------------------------------------------------------------------------
# Curves


def idm_fit(ctx: Context) -> Figure | Missing:
    """Simulated speed-density points per class against the IDM nominal speed u_i(k)."""
    b = ctx.benchmark
    if isinstance(b, Missing):
        return b
    # mixed traffic from the run itself; single-class rings from the IDM run (`--idm-run`,
    # default the run itself), as `queries.benchmark` checks u_i(k) against them
    mixed = b.cells.filter(
        (pl.col("phase") == "baseline") & (pl.col("av_percent") > 0) & (pl.col("av_percent") < 100)
    )
    idm_run = ctx.idm_run or ctx.run
    charts, notes = [], []
    for cls, nominal, color, speed in (
        ("HV", b.game.hv, HV_COLOR, "u_hv_mps"),
        ("AV", b.game.av, AV_COLOR, "u_av_mps"),
    ):
        single = b.idm_points.filter(pl.col("cls") == cls).select(
            "scenario",
            "rho_vpm",
            (pl.col("u_mps") / MPS_PER_MPH).alias("speed_mph"),
            pl.lit(f"{cls}-only ring (run {idm_run})").alias("source"),
        )
        points = mixed.filter(pl.col(speed).is_not_null() & pl.col(speed).is_not_nan()).select(
            "scenario",
            "rho_vpm",
            (pl.col(speed) / MPS_PER_MPH).alias("speed_mph"),
            pl.lit(f"mixed traffic (run {ctx.run})").alias("source"),
        )
        points = pl.concat([points, single])  # the single-class rings drawn on top
        points, note = thin(points)
        notes.append(note)
        k = np.linspace(0.0, nominal.jam_density_vpm, 200)
        curve = pl.DataFrame({"rho_vpm": k, "speed_mph": nominal.speed_mps(k) / MPS_PER_MPH})
        dots = (
            alt.Chart(ctx.data(points))
            .mark_circle(size=14, opacity=0.35)
            .encode(
                x=alt.X("rho_vpm:Q", title="total density [veh/mile/lane]"),
                y=alt.Y("speed_mph:Q", title=f"{cls} speed [mph]"),
                color=alt.Color(
                    "source:N",
                    title="Edie cells (no control)",
                    scale=alt.Scale(
                        domain=[
                            f"{cls}-only ring (run {idm_run})",
                            f"mixed traffic (run {ctx.run})",
                        ],
                        range=[color, "#7f7f7f"],
                    ),
                ),
                tooltip=[
                    alt.Tooltip("scenario:N"),
                    alt.Tooltip("rho_vpm:Q", title="density [veh/mile/lane]", format=".2f"),
                    alt.Tooltip("speed_mph:Q", title=f"{cls} speed [mph]", format=".2f"),
                ],
            )
        )
        line = (
            alt.Chart(ctx.data(curve))
            .mark_line(color="black")
            .encode(
                x="rho_vpm:Q",
                y="speed_mph:Q",
                tooltip=[
                    alt.Tooltip("rho_vpm:Q", title="k [veh/mile/lane]", format=".1f"),
                    alt.Tooltip(
                        "speed_mph:Q", title=f"the game model's IDM u_{cls}(k) [mph]", format=".2f"
                    ),
                ],
            )
        )
        charts.append(
            alt.layer(dots, line).properties(
                width=340, height=240, title=f"{cls} (class {1 if cls == 'HV' else 2})"
            )
        )
    chart = alt.hconcat(*charts).resolve_scale(color="independent")
    errors = {row["cls"]: row for row in b.idm.to_dicts()}
    check = "; ".join(
        f"{cls}-only rings: MAE {fmt(r['mae_mps'] / MPS_PER_MPH)} mph over {r['cells']} cells"
        for cls, r in errors.items()
    )
    return Figure(
        "idm",
        "Speed–density: simulation against the IDM",
        "Per class, the game model's nominal speed u_i(k), the IDM equilibrium with the "
        "simulation's parameters (black line), and the class's mean speed in each no-control "
        f"Edie cell ({b.window} window) against the cell's total density (points; single-class "
        "rings where the run has them). "
        + (
            check + f" (run {idm_run})."
            if check
            else f"Run {idm_run!r} has no single-class ring to check u_i(k) on: collect the "
            "`idm` profile and pass `--idm-run idm`."
        )
        + "".join(dict.fromkeys(notes)),
        chart,
    )


def _single_class_rings(ctx: Context, run: str) -> list[str]:
    """The single-class scenarios (`_av0`, `_av100`) of `run` with committed baseline episodes."""
    rows = ctx.con.execute(
        "select distinct scenario from episodes where run = ? and phase = 'baseline' order by 1",
        [run],
    ).fetchall()
    return [s for (s,) in rows if av_percent(s) in (0, 100)]


def idm_error(ctx: Context) -> Figure | Missing:
    """The game model's nominal speed u_i(k) against each single-class ring: error per density."""
    b = ctx.benchmark
    if isinstance(b, Missing):
        return b
    idm_run = ctx.idm_run or ctx.run
    rings = _single_class_rings(ctx, idm_run)
    per = idm_check_by_density(b.idm_points)
    if per.is_empty():
        why = (
            f"none of the single-class rings of run {idm_run!r} ({', '.join(rings)}) has an Edie "
            f"cell in the {b.window} window"
            if rings
            else f"run {idm_run!r} has no single-class ring (`_av0`, `_av100` baseline episodes): "
            "add `[idm] scenarios` to the profile or pass `--idm-run`"
        )
        return Missing("single-class rings", why)
    drawn = per.with_columns(
        error_mph=pl.col("mean_error_mps") / MPS_PER_MPH,
        mae_mph=pl.col("mae_mps") / MPS_PER_MPH,
        u_mph=pl.col("u_mps") / MPS_PER_MPH,
        model_u_mph=pl.col("model_u_mps") / MPS_PER_MPH,
    )
    color = alt.Color(
        "cls:N",
        title="ring (class)",
        scale=alt.Scale(domain=["HV", "AV"], range=[HV_COLOR, AV_COLOR]),
    )
    x = alt.X("density_vpm:Q", title="ring density [veh/mile/lane]", scale=alt.Scale(zero=True))
    base = alt.Chart(ctx.data(drawn)).encode(
        x=x,
        y=alt.Y("error_mph:Q", title="simulated − the game model's u_i(k) [mph]"),
        color=color,
        tooltip=[
            alt.Tooltip("scenario:N", title="ring"),
            alt.Tooltip("density_vpm:Q", title="ring density [veh/mile/lane]"),
            alt.Tooltip("rho_vpm:Q", title="mean cell density [veh/mile/lane]", format=".2f"),
            alt.Tooltip("u_mph:Q", title="simulated speed [mph]", format=".2f"),
            alt.Tooltip("model_u_mph:Q", title="model u_i(k) [mph]", format=".2f"),
            alt.Tooltip("error_mph:Q", title="mean error [mph]", format=".2f"),
            alt.Tooltip("mae_mph:Q", title="MAE [mph]", format=".2f"),
            alt.Tooltip("cells:Q", title="Edie cells"),
        ],
    )
    zero = (
        alt.Chart(ctx.data(pl.DataFrame({"y": [0.0]}))).mark_rule(color="#555555").encode(y="y:Q")
    )
    chart = alt.layer(
        zero, base.mark_line(point=alt.OverlayMarkDef(size=60, filled=True))
    ).properties(width=520, height=260)
    rows = "".join(
        f"<tr><td>{r['cls']}</td><td>{r['scenario']}</td><td>{r['density_vpm']}</td>"
        f"<td>{fmt(r['rho_vpm'])}</td><td>{r['cells']}</td><td>{r['episodes']}</td>"
        f"<td>{fmt(r['u_mph'])} ({fmt(r['u_mps'])})</td>"
        f"<td>{fmt(r['model_u_mph'])} ({fmt(r['model_u_mps'])})</td>"
        f"<td>{fmt(r['error_mph'])} ({fmt(r['mean_error_mps'])})</td>"
        f"<td>{fmt(r['mae_mph'])} ({fmt(r['mae_mps'])})</td></tr>"
        for r in drawn.to_dicts()
    )
    absent = sorted(set(rings) - set(per["scenario"].to_list()))
    table = (
        "<table><thead><tr><th>class</th><th>ring</th><th>density [veh/mile/lane]</th>"
        "<th>mean cell density [veh/mile/lane]</th><th>Edie cells</th><th>episodes</th>"
        "<th>simulated speed [mph] ([m/s])</th><th>the game model's u_i(k) [mph] ([m/s])</th>"
        "<th>error, simulated − model [mph] ([m/s])</th><th>MAE [mph] ([m/s])</th></tr></thead>"
        f"<tbody>{rows}</tbody></table>"
        + (
            f"<p class='note'>No cell in the {b.window} window from {', '.join(absent)} "
            "(a ring that never reaches the equilibrium criteria adds none; "
            "<code>--window loaded</code> takes every cell after loading).</p>"
            if absent
            else ""
        )
    )
    return Figure(
        "idm_error",
        "The game model's nominal speeds against the single-class rings",
        "Per single-class ring of run "
        f"{idm_run} (HV-only: class 1, AV-only: class 2), the mean over its no-control Edie cells "
        f"({b.window} window) of the simulated class speed minus the game model's nominal IDM "
        "speed u_i(k) at the cell's density (the model's equilibrium with the simulation's IDM "
        "parameters); negative: the ring is slower than the model. The table gives both speeds "
        "and the error per density in mph and m/s.",
        chart,
        table,
    )


def lambda_loss(ctx: Context) -> Figure | Missing:
    """The loss L(λ) over [0, 1] with λ* (the paper's figure), flagged when λ* is on a bound."""
    b = ctx.benchmark
    if isinstance(b, Missing):
        return b
    if b.fit is None:
        return Missing(
            "λ fit", f"no density pair with both classes in the eval cells of the {b.window} window"
        )
    fit = b.fit
    flags = lambda_flags(fit)
    curve = fit.curve()
    rules = pl.DataFrame({"lam": [fit.lam, paper.LAMBDA], "which": ["λ* (this run)", "λ* (paper)"]})
    loss_title = f"loss L(λ) [{LOSS_UNIT}]"
    line = (
        alt.Chart(ctx.data(curve, 6))
        .mark_line(color="black")
        .encode(
            x=alt.X("lam:Q", title="surplus split factor λ (HVs' share of the surplus)"),
            y=alt.Y("loss:Q", title=loss_title, scale=alt.Scale(zero=False)),
            tooltip=[
                alt.Tooltip("lam:Q", title="λ", format=".3f"),
                alt.Tooltip("loss:Q", title=loss_title, format=",.3f"),
            ],
        )
    )
    marks = (
        alt.Chart(ctx.data(rules, 6))
        .mark_rule(strokeWidth=2)
        .encode(
            x="lam:Q",
            color=alt.Color(
                "which:N",
                title=None,
                scale=alt.Scale(domain=rules["which"].to_list(), range=[DRL_COLOR, BASELINE_COLOR]),
            ),
            strokeDash=alt.StrokeDash(
                "which:N", scale=alt.Scale(domain=rules["which"].to_list(), range=[[1, 0], [6, 4]])
            ),
            tooltip=[alt.Tooltip("which:N"), alt.Tooltip("lam:Q", format=".4f")],
        )
    )
    flag = ""
    if flags["note"]:
        where = f" (λ = {fmt(flags['bound'])} of [0, 1])" if flags["on_bound"] else ""
        flag = f"λ* = {fit.lam:.4f}, {flags['note']}{where}"
    title = alt.TitleParams(flag or " ", color=WARN_COLOR, fontSize=13, anchor="start")
    chart = alt.layer(line, marks).properties(width=520, height=280, title=title)
    return Figure(
        "lambda",
        "Optimal surplus split factor",
        (f"{flag}. " if flag else "")
        + f"The loss L(λ) [{LOSS_UNIT}] between the DRL class speeds and the game model's over "
        f"λ ∈ [0, 1], on {fit.pairs} density pairs of the eval cells ({b.window} window), "
        "L(λ) = Σ over pairs of [Σ_i w_i·|ū_i − û_i(λ)|]², speeds in m/s: λ* = "
        f"{fmt(fit.lam, 4)} (paper {paper.LAMBDA}); MAE HV "
        f"{fmt(fit.mae_hv_mps / MPS_PER_MPH)} mph, AV {fmt(fit.mae_av_mps / MPS_PER_MPH)} mph, "
        f"weighted {fmt(fit.mae_weighted_mps / MPS_PER_MPH)} mph (paper, read as mph: "
        + ", ".join(f"{paper.MAE_MPH[k]:.2f}" for k in ("HV", "AV", "weighted"))
        + ").",
        chart,
    )


def fundamental_diagrams(ctx: Context) -> Figure | Missing:
    b = ctx.benchmark
    if isinstance(b, Missing):
        return b
    fd = b.fundamental
    bounds = b.segregation.bounds
    points = fd.points.select(
        "scenario",
        "av_percent",
        "rho_vpm",
        "q_vph_lane",
        series=pl.col("phase").replace_strict(PHASE_LABELS, default=pl.col("phase")),
    )
    # the paper's panels are the mixed shares; a run's single-class rings are the IDM figures'
    shares = sorted(s for s in points["av_percent"].unique().to_list() if 0 < s < 100)
    if not shares:
        return Missing("fundamental diagrams", "no mixed-traffic eval or baseline Edie cells")
    curve_names = {
        "q_cr_vph_lane": "the game model: collective rationality",
        "q_one_pipe_vph_lane": "the game model: 1-pipe (fully mixed)",
    }
    curves = fd.curves.unpivot(
        index=["av_percent", "rho_vpm"], on=list(curve_names), variable_name="curve",
        value_name="q_vph_lane",
    ).with_columns(series=pl.col("curve").replace_strict(curve_names))  # fmt: skip
    domain = [PHASE_LABELS["eval"], PHASE_LABELS["baseline"], *curve_names.values()]
    color = alt.Color(
        "series:N",
        title=None,
        scale=alt.Scale(domain=domain, range=[DRL_COLOR, BASELINE_COLOR, "black", "#999999"]),
    )
    top = max(80.0, 10 * math.ceil((points["rho_vpm"].max() or 0) / 10 + 0.5))
    x = alt.X("rho_vpm:Q", title=DENSITY_TITLE, scale=alt.Scale(domain=[0, top]))
    y = alt.Y("q_vph_lane:Q", title=FLOW_TITLE)
    both = "both phases"
    phase = alt.param(
        name="fd_phase",
        value=both,
        bind=alt.binding_radio(
            options=[both, PHASE_LABELS["eval"], PHASE_LABELS["baseline"]], name="points: "
        ),
    )
    charts, notes = [], []
    for share in shares:
        drawn, note = thin(points.filter(pl.col("av_percent") == share).drop("av_percent"))
        notes.append(note)
        dots = (
            alt.Chart(ctx.data(drawn, 3))
            .transform_filter(f"fd_phase == '{both}' || datum.series == fd_phase")
            .mark_circle(size=12, opacity=0.4)
            .encode(
                x=x,
                y=y,
                color=color,
                tooltip=[
                    alt.Tooltip("scenario:N"),
                    alt.Tooltip("series:N", title="phase"),
                    alt.Tooltip("rho_vpm:Q", title=DENSITY_TITLE, format=".2f"),
                    alt.Tooltip("q_vph_lane:Q", title=FLOW_TITLE, format=".0f"),
                ],
            )
        )
        lines = (
            alt.Chart(
                ctx.data(
                    curves.filter((pl.col("av_percent") == share) & (pl.col("rho_vpm") <= top))
                )
            )
            .mark_line(strokeWidth=2)
            .encode(
                x=x,
                y=y,
                color=color,
                detail="curve:N",
                tooltip=[
                    alt.Tooltip("series:N"),
                    alt.Tooltip("rho_vpm:Q", title=DENSITY_TITLE, format=".1f"),
                    alt.Tooltip("q_vph_lane:Q", title=FLOW_TITLE, format=".0f"),
                ],
            )
        )
        layers = [dots, lines]
        seg = bounds.filter(
            (pl.col("av_percent") == share) & pl.col("segregated_max_vph_lane").is_not_null()
        ).select(
            "lanes_av",
            "at_edge",
            rho_vpm="density_vpm",
            q_vph_lane="segregated_max_vph_lane",
            bound_vph_lane="bound_vph_lane",
        )
        if not seg.is_empty():  # perfect segregation's maximum, from the single-class rings
            layers.append(
                alt.Chart(ctx.data(seg))
                .mark_point(shape="diamond", size=90, filled=True, color="black")
                .encode(
                    x=x,
                    y=y,
                    tooltip=[
                        alt.Tooltip("q_vph_lane:Q", title=SEGREGATED_TITLE, format=".0f"),
                        alt.Tooltip("bound_vph_lane:Q", title="bound [veh/h/lane]", format=".0f"),
                        alt.Tooltip("lanes_av:Q", title="AV lanes"),
                        alt.Tooltip("rho_vpm:Q", title=DENSITY_TITLE, format=".1f"),
                        alt.Tooltip("at_edge:N", title="at the edge of the measured range"),
                    ],
                )
            )
        charts.append(alt.layer(*layers).properties(width=300, height=240, title=f"{share} % AV"))
    chart = alt.hconcat(*charts).add_params(phase)
    gains = fd.gains.filter(pl.col("av_percent").is_in(shares)).join(
        bounds.select("av_percent", "bound_vph_lane", "not_measured"), on="av_percent", how="left"
    )
    paper = {25: 90, 50: 130, 75: 98}
    rows = "".join(
        f"<tr><td>{r['av_percent']} %</td><td>{fmt(r['sim_max_drl_vph_lane'], 4)}</td>"
        f"<td>{fmt(r['sim_max_baseline_vph_lane'], 4)}</td><td>{fmt(r['sim_gain_vph_lane'], 3)}"
        f"</td><td>{fmt(r['model_gain_vph_lane'], 3)}</td>"
        f"<td>{r['not_measured'] or fmt(r['bound_vph_lane'], 3)}</td>"
        f"<td>{paper.get(r['av_percent'], '—')}</td></tr>"
        for r in gains.to_dicts()
    )
    table = (
        "<table><thead><tr><th>AV share</th><th>max flow, DRL</th><th>max flow, no control</th>"
        "<th>gain, simulated (DRL − no control)</th>"
        "<th>the game model's max CR − max 1-pipe flow</th>"
        "<th>segregation bound (perfect segregation − no control, from the single-class "
        "rings)</th><th>gain, paper (simulated)</th>"
        "</tr></thead>"
        f"<tbody>{rows}</tbody></table><p class='note'>Maximum flows [veh/h/lane] are the "
        "largest mean flow over 1 veh/mile/lane density bins holding enough cells. The "
        "segregation bound (black diamond: perfect segregation's maximum flow at the ring's mean "
        "density) is computed from the single-class rings' diagrams, interpolated, with each "
        "class in lanes of its own: a bound, not a measurement of mixed traffic.</p>"
    )
    return Figure(
        "fundamental",
        "Fundamental diagrams per AV share",
        f"Flow against total density of the Edie cells ({b.window} window; points: DRL "
        "control red, no control blue) with the game model's collective-rationality (black) "
        "and fully mixed 1-pipe (grey) curves along the share's density ray; the table sets "
        "the simulated maximum-flow improvements beside the paper's (also simulated) and the "
        "game model's own figure." + "".join(dict.fromkeys(notes)),
        chart,
        table,
    )


def surplus_vs_gain(ctx: Context) -> Figure | Missing:
    b = ctx.benchmark
    if isinstance(b, Missing):
        return b
    if b.regression is None or b.surplus.is_empty():
        return Missing("surplus regression", "too few eval cells with a spatial organisation gain")
    reg = b.regression
    episodes = episode_regression(b.surplus)
    per_episode = (
        "On one point per eval episode (its mean gain and mean surplus; episodes are "
        f"independent runs): slope {fmt(episodes.slope)}, intercept {fmt(episodes.intercept)}, "
        f"p = {fmt(episodes.p_value, 2)}, r = {fmt(episodes.r, 2)}, n = {episodes.n}."
        if episodes is not None
        else "Too few eval episodes for the regression on one point per episode."
    )
    pts = b.surplus.filter(pl.col("gain").is_not_null() & pl.col("surplus_pct").is_not_null())
    pts = pts.with_columns(
        av_share=pl.Series([scenario_parts(name)[1] for name in pts["scenario"]], dtype=pl.Int64)
    )
    drawn, note = thin(pts)
    lo, hi = float(pts["gain"].min()), float(pts["gain"].max())
    line_df = pl.DataFrame(
        {
            "gain": [lo, hi],
            "surplus_pct": [reg.slope * lo + reg.intercept, reg.slope * hi + reg.intercept],
        }
    )
    dots = (
        alt.Chart(ctx.data(drawn))
        .mark_circle(opacity=0.5)
        .encode(
            x=alt.X("gain:Q", title="improvement of spatial organisation ΔM [dimensionless]"),
            y=alt.Y("surplus_pct:Q", title="the game model's cooperation surplus [%]"),
            size=alt.Size(
                "rho_vpm:Q", title="total density [veh/mile/lane]", scale=alt.Scale(range=[8, 120])
            ),
            color=alt.Color("av_share:O", title="AV share [%]", scale=alt.Scale(scheme="viridis")),
            tooltip=[
                alt.Tooltip("scenario:N"),
                alt.Tooltip("episode:Q"),
                alt.Tooltip("section:Q"),
                alt.Tooltip("t0_s:Q", title="interval start [s]"),
                alt.Tooltip("rho_hv:Q", title="ρ_HV [veh/mile/lane]"),
                alt.Tooltip("rho_av:Q", title="ρ_AV [veh/mile/lane]"),
                alt.Tooltip("gain:Q", title="ΔM", format=".4f"),
                alt.Tooltip("surplus_pct:Q", title="surplus [%]", format=".3f"),
            ],
        )
    )
    line = (
        alt.Chart(ctx.data(line_df, 6))
        .mark_line(color="black", strokeWidth=2)
        .encode(x="gain:Q", y="surplus_pct:Q")
    )
    chart = alt.layer(dots, line).properties(width=560, height=340)
    return Figure(
        "surplus",
        "Cooperation surplus against spatial organisation gain",
        f"One point per eval Edie cell ({b.window} window; size: total density): the game "
        "model's cooperation surplus at the cell's class densities against the mean spatial "
        "organisation gain over its steps, with the least-squares line: slope "
        f"{fmt(reg.slope)} % per unit ΔM, intercept {fmt(reg.intercept)} %, p = "
        f"{fmt(reg.p_value, 2)}, Pearson r = {fmt(reg.r, 2)}, n = {reg.n} (paper: 2.34, 3.18, "
        f"p ≈ 0, r = 0.53). Caveat: {CELL_CAVEAT}. {per_episode}" + note,
        chart,
    )
