"""Figures of the traffic's organisation over time: platoons, Hellinger distances, time-space.

The platoon and Hellinger figures draw the `platoons()` and `hellinger()` relations (the paper's
default parameters) under DRL control against no control, each phase averaged over its episodes
in bins of `BIN_S`. The time-space diagram draws every row of one episode's `steps` (and of its
no-control twin): each row's step is the straight piece from pos - u·dt to pos, as the lake's
Euler update moves it, rasterised into one image per lane with speed as colour, so that a
1200 s episode of 130 vehicles is a few images, not 156,000 marks.
"""

from __future__ import annotations

import base64
import io
import math

import altair as alt
import numpy as np
import polars as pl
from PIL import Image

from viz.report.context import Context, Figure
from viz.report.style import PHASE_LABELS, PHASE_SCALE
from viz.sources import Missing

BIN_S = 10.0  # [s] the time bins of the series over time (each phase averaged over episodes)
ALL_SCENARIOS = "all scenarios"

# Speed colours of the time-space diagram: viridis at nine stops (slow dark, fast yellow), the
# same stops in the raster and in the chart's legend, both interpolated linearly in RGB.
SPEED_STOPS = (
    "#440154", "#472d7b", "#3b528b", "#2c728e", "#21918c",
    "#28ae80", "#5ec962", "#addc30", "#fde725",
)  # fmt: skip
SPEED_LEVELS = 64  # distinct colours in the raster (its palette)
PANEL_W, PANEL_H = 560, 130  # [px] one lane of one phase, as drawn
RASTER_SCALE = 2  # raster pixels per drawn pixel: sharp in the 2x PNG too


def _profile_value(ctx: Context, path: str) -> float:
    """A number from the run's profile snapshot, e.g. `$.ring.length_m`."""
    row = ctx.one("select cast(profile -> ? as double) from runs where run = ?", [path, ctx.run])
    if row is None or row[0] is None:
        raise LookupError(f"run {ctx.run!r}: its profile has no {path}")
    return float(row[0])


def _binned(ctx: Context, relation: str, columns: tuple[str, ...]) -> pl.DataFrame:
    """Per scenario with eval episodes (not, e.g., a run's single-class rings), phase and `BIN_S`
    bin: the mean of `columns` over the phase's episodes."""
    # means of ordered lists: the rows come in the order DuckDB's threads deliver them
    means = ", ".join(f"list_avg(list({c} order by episode, t)) as {c}" for c in columns)
    return ctx.frame(
        f"select scenario, phase, floor(t / ?) * ? as t, {means}, "
        "count(distinct episode) as episodes "
        f"from {relation} where run = ? and phase in ('eval', 'baseline') "
        "and scenario in (select scenario from episodes where run = ? and phase = 'eval') "
        "group by all order by all",
        [BIN_S, BIN_S, ctx.run, ctx.run],
    ).with_columns(series=pl.col("phase").replace_strict(PHASE_LABELS))


def _over_time(
    ctx: Context,
    df: pl.DataFrame,
    picker: str,
    panels: tuple[tuple[str, str, str], ...],
    loading_s: float,
) -> alt.TopLevelMixin:
    """One line panel per (column, panel title, y title), DRL against no control, a scenario picked
    (or all pooled); the loading period shaded."""
    scenarios = sorted(df["scenario"].unique().to_list())
    pick = alt.param(
        name=picker,
        value=scenarios[0],
        bind=alt.binding_select(options=[ALL_SCENARIOS, *scenarios], name="scenario "),
    )
    data = ctx.data(df)
    loading = ctx.data(pl.DataFrame({"t0": [0.0], "t1": [loading_s]}))
    charts = []
    for n, (column, title, y_title) in enumerate(panels):
        x = alt.X("t:Q", title="simulation time [s]", scale=alt.Scale(nice=False))
        shade = (
            alt.Chart(loading)
            .mark_rect(color="#eeeeee")
            .encode(x=alt.X("t0:Q", title="simulation time [s]"), x2="t1:Q")
        )
        line = (
            alt.Chart(data)
            .transform_filter(f"{picker} == '{ALL_SCENARIOS}' || datum.scenario == {picker}")
            # a name of its own per panel: Vega-Lite merges equal-looking dataflows
            .transform_aggregate(**{f"mean_{column}": f"mean({column})"}, groupby=["series", "t"])
            .mark_line(strokeWidth=1.5)
            .encode(
                x=x,
                y=alt.Y(f"mean_{column}:Q", title=y_title),
                color=alt.Color("series:N", scale=PHASE_SCALE, title=None),
                tooltip=[
                    alt.Tooltip("series:N", title="phase"),
                    alt.Tooltip("t:Q", title=f"t [s] (bin of {BIN_S:g} s)"),
                    alt.Tooltip(f"mean_{column}:Q", title=y_title, format=".3f"),
                ],
            )
        )
        layer = alt.layer(shade, line).properties(
            width=330, height=200, title=f"({chr(ord('a') + n)}) {title}"
        )
        charts.append(layer.add_params(pick) if n == 0 else layer)
    # the picked scenario named above the panels (also in the PNG, which has no picker)
    title = alt.TitleParams(text=alt.ExprRef(f"'scenario: ' + {picker}"), anchor="start")
    return alt.hconcat(*charts, title=title)


def platoon_dynamics(ctx: Context) -> Figure | Missing:
    """Pe, Ps and the mean platoon size over time, DRL against no control (paper, section 5.3)."""
    missing = ctx.need(phases=("eval", "baseline"))
    if missing:
        return missing
    df = _binned(ctx, "platoons()", ("pe", "ps", "n_av_in_platoons", "n_platoons"))
    if df.is_empty():
        return Missing("platoons", f"no rows for run {ctx.run!r}")
    # the mean platoon size of a bin: AVs in platoons per platoon, both averaged over the bin
    df = df.with_columns(size=pl.col("n_av_in_platoons") / pl.col("n_platoons"))
    chart = _over_time(
        ctx,
        df,
        "platoon_scenario",
        (
            ("pe", "Pe: share of AVs in platoons", "Pe"),
            ("ps", "Ps: platoons per AV", "Ps"),
            ("size", "mean platoon size", "AVs per platoon"),
        ),
        ctx.loading_s,
    )
    return Figure(
        "platoons",
        "Platooning over time",
        "The paper's constant-time-headway platoons of AVs (`platoons()`, h = 1 s, d0 = 1 m): "
        "(a) Pe, the share of AVs in a platoon, (b) Ps, platoons per AV (B = Pe − Ps is the "
        "platooning benefit), (c) the mean platoon size (AVs in platoons per platoon), under DRL "
        f"control and without, each averaged over the phase's episodes in {BIN_S:g} s bins; "
        "the loading period is shaded. Pick a scenario, or pool them.",
        chart,
    )


def hellinger_dynamics(ctx: Context) -> Figure | Missing:
    """The 1-D and 2-D Hellinger distances between AVs and HVs over time (paper, section 5.3)."""
    missing = ctx.need(phases=("eval", "baseline"))
    if missing:
        return missing
    df = _binned(ctx, "hellinger()", ("h1", "h2"))
    if df.is_empty():
        return Missing("hellinger", f"no rows for run {ctx.run!r}")
    chart = _over_time(
        ctx,
        df,
        "hellinger_scenario",
        (
            ("h1", "1-D: AV and HV shares over the lanes", "H1"),
            ("h2", "2-D: over lanes × 10 cells", "H2"),
        ),
        ctx.loading_s,
    )
    return Figure(
        "hellinger",
        "Hellinger distance between AVs and HVs over time",
        "How differently AVs and HVs spread over the ring (`hellinger()`, 0 = the same "
        "distribution, 1 = disjoint): (a) over the lanes, (b) over lanes × 10 cells along the "
        f"ring, under DRL control and without, each averaged over the phase's episodes in "
        f"{BIN_S:g} s bins; the loading period is shaded. Pick a scenario, or pool them.",
        chart,
    )


# --------------------------------------------------------------------------------------------
# Time-space diagram


def _stops_rgb() -> np.ndarray:
    return np.array([[int(h[i : i + 2], 16) for i in (1, 3, 5)] for h in SPEED_STOPS], float)


def speed_palette(levels: int = SPEED_LEVELS) -> np.ndarray:
    """`levels` RGB colours, uint8 [levels, 3], from slow to fast (linear in RGB between stops)."""
    stops = _stops_rgb()
    at = np.linspace(0.0, len(stops) - 1, levels)
    lo = np.floor(at).astype(int).clip(max=len(stops) - 2)
    frac = (at - lo)[:, None]
    return np.round(stops[lo] * (1 - frac) + stops[lo + 1] * frac).astype(np.uint8)


def raster(
    t: np.ndarray,
    pos: np.ndarray,
    speed: np.ndarray,
    *,
    t_range: tuple[float, float],
    ring_m: float,
    step_s: float,
    v_max: float,
    size: tuple[int, int],
) -> Image.Image:
    """One lane's time-space image: each row's step from (t - dt, pos - u·dt) to (t, pos).

    x is time (left to right over `t_range`), y position along the ring (0 at the bottom),
    colour the speed on `speed_palette` (0 to `v_max`); white where no vehicle passed.
    """
    width, height = size
    t0, t1 = t_range
    px_per_s, px_per_m = width / (t1 - t0), height / ring_m
    # enough samples along each step that consecutive ones are at most half a pixel apart
    span = max(step_s * px_per_s, float(np.max(speed, initial=0.0)) * step_s * px_per_m)
    k = max(2, math.ceil(2 * span) + 1)
    f = np.linspace(0.0, 1.0, k)[None, :]  # 0: start of the step, 1: its end (the row)
    ts = t[:, None] - step_s * (1 - f)
    ps = (pos[:, None] - speed[:, None] * step_s * (1 - f)) % ring_m
    col = np.clip(((ts - t0) * px_per_s).astype(int), 0, width - 1)
    row = np.clip(height - 1 - (ps * px_per_m).astype(int), 0, height - 1)
    level = np.clip((speed / v_max * (SPEED_LEVELS - 1)).round().astype(int), 0, SPEED_LEVELS - 1)
    image = np.zeros((height, width), np.uint8)  # palette index 0: white
    image[row.ravel(), col.ravel()] = np.repeat(level + 1, k)
    out = Image.fromarray(image, mode="P")
    palette = np.vstack([[255, 255, 255], speed_palette()]).astype(np.uint8)
    out.putpalette(palette.ravel().tolist())
    return out


def _data_url(image: Image.Image) -> str:
    buf = io.BytesIO()
    image.save(buf, format="PNG", optimize=True)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def chosen_episode(ctx: Context) -> tuple[str, str, int] | Missing:
    """(phase, scenario, episode) of the diagram: `--episode`, else the first eval episode."""
    if ctx.episode is not None:
        scenario, _, number = ctx.episode.partition("/")
        if not number.isdigit():
            raise LookupError(
                f"--episode {ctx.episode!r}: must be SCENARIO/EPISODE, e.g. d70_av75/0"
            )
        row = ctx.one(
            "select phase from episodes where run = ? and scenario = ? and episode = ? "
            "and phase in ('eval', 'baseline') order by phase = 'eval' desc limit 1",
            [ctx.run, scenario, int(number)],
        )
        if row is None:
            raise LookupError(
                f"--episode {ctx.episode}: run {ctx.run!r} has no such eval or baseline episode"
            )
        return row[0], scenario, int(number)
    missing = ctx.need(phases=("eval",)) and ctx.need(phases=("baseline",))  # needs either
    if missing:
        return missing
    row = ctx.one(
        "select phase, scenario, episode from episodes where run = ? "
        "and phase in ('eval', 'baseline') order by phase = 'eval' desc, scenario desc, episode "
        "limit 1",
        [ctx.run],
    )
    return row[0], row[1], row[2]


def time_space(ctx: Context) -> Figure | Missing:
    """Per lane, every vehicle's trajectory in time and space with its speed as colour."""
    chosen = chosen_episode(ctx)
    if isinstance(chosen, Missing):
        return chosen
    phase, scenario, episode = chosen
    ring_m = _profile_value(ctx, "$.ring.length_m")
    lanes = int(_profile_value(ctx, "$.ring.lanes"))
    step_s = _profile_value(ctx, "$.sim.step_s")
    loading_s = ctx.loading_s
    shown = [(phase, episode)]
    if phase == "eval":  # beside its no-control twin, the baseline episode with the same seed
        twin = ctx.one(
            "select twin_episode from twins where run = ? and scenario = ? and phase = 'eval' "
            "and twin_run = run and twin_phase = 'baseline' and episode = ?",
            [ctx.run, scenario, episode],
        )
        if twin is not None:
            shown.append(("baseline", twin[0]))
    sim_s = ctx.one(
        "select sim_s from episodes where run = ? and phase = ? and scenario = ? and episode = ?",
        [ctx.run, phase, scenario, episode],
    )[0]
    v_max = 5.0 * math.ceil(_profile_value(ctx, "$.vehicles.av_max_speed_mps[1]") / 5.0)
    size = (PANEL_W * RASTER_SCALE, PANEL_H * RASTER_SCALE)
    images = []
    for ph, ep in shown:
        cols = ctx.con.execute(
            "select lane, t, pos_m, speed_mps from steps where run = ? and phase = ? "
            "and scenario = ? and episode = ?",
            [ctx.run, ph, scenario, ep],
        ).fetchnumpy()
        for lane in range(lanes):
            mask = cols["lane"] == lane
            image = raster(
                cols["t"][mask].astype(np.float64),
                cols["pos_m"][mask].astype(np.float64),
                cols["speed_mps"][mask].astype(np.float64),
                t_range=(0.0, float(sim_s)),
                ring_m=ring_m,
                step_s=step_s,
                v_max=v_max,
                size=size,
            )
            images.append(
                {
                    "series": f"{PHASE_LABELS[ph]} (episode {ep})",
                    "lane": f"lane {lane}" + (" (rightmost)" if lane == 0 else ""),
                    "lane_order": -lane,
                    "t0": 0.0,
                    "t1": float(sim_s),
                    "p0": 0.0,
                    "p1": ring_m,
                    "url": _data_url(image),
                }
            )
    x = alt.X(
        "t0:Q", title="simulation time [s]", scale=alt.Scale(domain=[0, float(sim_s)], nice=False)
    )
    y = alt.Y("p0:Q", title=None, scale=alt.Scale(domain=[0, ring_m], nice=False))
    picture = (
        alt.Chart()
        .mark_image(aspect=False, smooth=True)
        .encode(x=x, x2="t1:Q", y=y, y2="p1:Q", url="url:N")
    )
    loading = (
        alt.Chart()
        .transform_calculate(end=f"{loading_s}")
        .mark_rule(color="#999999", strokeDash=[4, 3])
        .encode(x="end:Q")
    )
    # the colour legend: the palette's stops over the speeds, on marks that are not drawn
    legend = (
        alt.Chart()
        .transform_calculate(speed="0")
        .mark_point(opacity=0)
        .encode(
            x="t0:Q",
            y="p0:Q",
            color=alt.Color(
                "speed:Q",
                title="speed [m/s]",
                scale=alt.Scale(domain=[0, v_max], range=list(SPEED_STOPS), interpolate="rgb"),
            ),
        )
    )
    chart = (
        alt.layer(picture, loading, legend, data=ctx.data(pl.DataFrame(images)))
        .properties(width=PANEL_W, height=PANEL_H)
        .facet(
            row=alt.Row(
                "lane:N", title="position along the ring [m]", sort=alt.SortField("lane_order")
            ),
            column=alt.Column("series:N", title=None, sort=alt.SortField("series")),
            spacing=8,
        )
    )
    twin_note = (
        " beside its no-control twin (the baseline episode with the same seed)"
        if len(shown) > 1
        else ""
    )
    return Figure(
        "time_space",
        f"Time-space diagram per lane: {scenario}",
        f"Every vehicle of {scenario} {PHASE_LABELS[phase]} episode {episode}{twin_note}, lane "
        "by lane (lane 0 the rightmost): its position along the ring over time, coloured by "
        "its speed, each step drawn from where the vehicle was to where it is; a vehicle "
        "leaves a panel when it changes lane. Jams are dark bands running backwards; the "
        f"dashed line ends the {loading_s:g} s loading period. `viz report --episode "
        "SCENARIO/EPISODE` picks another episode.",
        chart,
    )
