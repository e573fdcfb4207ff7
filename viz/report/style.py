"""Shared look of the report's charts: the paper's colours and units, and data as plain values."""

from __future__ import annotations

import math
import re
from typing import Any

import altair as alt
import polars as pl

AV_COLOR = "#d62728"  # red, as the paper's SUMO screenshots
HV_COLOR = "#2ca02c"  # green
CLASS_SCALE = alt.Scale(domain=["AV", "HV", "ALL"], range=[AV_COLOR, HV_COLOR, "#555555"])
DRL_COLOR = "#d62728"  # the paper's fundamental diagrams: DRL control red, no control blue
BASELINE_COLOR = "#1f77b4"
WARN_COLOR = "#b35900"  # words that qualify a figure: a λ* on a bound, a verdict not established
PHASE_LABELS = {"eval": "DRL control", "baseline": "no control"}
PHASE_SCALE = alt.Scale(
    domain=[PHASE_LABELS["eval"], PHASE_LABELS["baseline"]], range=[DRL_COLOR, BASELINE_COLOR]
)
# the policies an eval (DRL) episode is compared with on the same seeds
POLICY_LABELS = PHASE_LABELS | {
    "keep": "keep (never change lane)",
    "random": "random changes",
    "seek": "lane seeker",
}
POLICY_SCALE = alt.Scale(
    domain=list(POLICY_LABELS.values()),
    range=[DRL_COLOR, BASELINE_COLOR, "#7f7f7f", "#ff9f1c", "#9467bd"],
)
PARETO_SCALE = alt.Scale(
    domain=["Pareto-efficient", "not Pareto-efficient", "not judged"],
    range=["#2ca02c", "#d62728", "#bbbbbb"],
)

DENSITY_TITLE = "density [veh/mile/lane]"
FLOW_TITLE = "flow [veh/h/lane]"
SPEED_TITLE = "speed [mph]"

SCENARIO_RE = re.compile(r"^d(\d+)_av(\d+)$")


def scenario_parts(scenario: str) -> tuple[int | None, int | None]:
    """(density [veh/mile/lane], AV share [%]) of a scenario name such as `d40_av50`."""
    m = SCENARIO_RE.match(scenario)
    return (int(m[1]), int(m[2])) if m else (None, None)


def rows(df: pl.DataFrame, digits: int = 4) -> list[dict[str, Any]]:
    """A DataFrame as chart data rows: floats rounded, NaN and infinities as nulls."""
    df = df.with_columns(pl.col(pl.Float32, pl.Float64).round(digits).fill_nan(None))
    out = df.to_dicts()
    for row in out:
        for key, value in row.items():
            if isinstance(value, float) and not math.isfinite(value):
                row[key] = None
    return out


MAX_POINTS = 20_000  # scatter points per chart: past this a browser draws and hovers slowly


def thin(df: pl.DataFrame, max_rows: int = MAX_POINTS) -> tuple[pl.DataFrame, str]:
    """At most `max_rows` rows (every n-th, deterministic) and a caption note when thinned.

    Only what is drawn is thinned: every statistic a figure states comes from all the rows.
    """
    if df.height <= max_rows:
        return df, ""
    step = math.ceil(df.height / max_rows)
    return df.gather_every(step), f" Points drawn: one in {step} of {df.height:,}."


def fmt(value: Any, digits: int = 3) -> str:
    """A number for tables and captions: '—' for missing, else `digits` significant digits."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return f"{value:.{digits}g}" if abs(value) < 10**digits else f"{value:.0f}"
    return str(value)


def pct(value: Any, digits: int = 3) -> str:
    return "—" if value is None else f"{fmt(100 * value, digits)} %"
