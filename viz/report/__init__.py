"""The offline HTML report of a run: every figure of the paper that comes from data.

`write_report(con, run, out)` writes `<out>/<run>/index.html` (self-contained: it opens from
disk with no network) and `<out>/<run>/figures/<key>.vl.json`, each figure's Vega-Lite spec
with its data, plus `<key>.png` (at `PNG_SCALE`) and `<key>.svg` through vl-convert when
asked. A figure whose relation or phase the lake lacks is listed as missing, with the reason,
instead of failing the report.
"""

from __future__ import annotations

import html
import json
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import duckdb

from queries.game.data import WINDOWS
from viz.report import figures_attainment as attainment
from viz.report import figures_dynamics as dynamics
from viz.report import figures_fleets as fleets
from viz.report import figures_game as game
from viz.report import figures_mechanism as mechanism
from viz.report.context import Context, Figure
from viz.report.headline import FAILED_STYLE, headline_html
from viz.report.page import render
from viz.sources import Missing

__all__ = ["FAILED_STYLE", "FIGURES", "PNG_SCALE", "Report", "headline_html", "write_report"]

PNG_SCALE = 2  # PNG pixels per chart pixel: sharp on high-density screens and in print

# (key, title, builder, the paper's figure label), in the paper's order
FIGURES: tuple[tuple[str, str, Callable[[Context], Figure | Missing], str], ...] = (
    ("reward", "DRL training reward curves", attainment.reward_curves, "fig:reward"),
    ("pareto", "Attainment of Pareto efficiency", attainment.pareto_attainment, "fig:Pareto"),
    ("idm", "Speed–density: simulation against the IDM", game.idm_fit, "fig:u_k_IDM"),
    (
        "idm_error",
        "The game model's nominal speeds against the single-class rings",
        game.idm_error,
        "fig:u_k_IDM",
    ),
    ("lambda", "Optimal surplus split factor", game.lambda_loss, "fig:optimal_lambda"),
    ("first_order", "First-order comparison with the game", game.first_order, "fig:first_order"),
    (
        "second_order_differences",
        "Second-order comparison: HV − AV differences",
        game.second_order_differences,
        "fig:second_order_HV_AV",
    ),
    (
        "second_order_improvements",
        "Second-order comparison: improvements over the fully mixed regime",
        game.second_order_improvements,
        "fig:second_order_s_nos",
    ),
    ("fundamental", "Fundamental diagrams per AV share", game.fundamental_diagrams, "fig:q-k"),
    (
        "lane_changes",
        "Lane-change frequency, DRL control against no control",
        mechanism.lane_change_frequency,
        "fig:LC_compare",
    ),
    # the paper's future work: several fleets of AVs (drawn only where a run has them)
    ("fleets", "AVs by fleet", fleets.fleet_split, "sec:conclusion"),
    ("platoons", "Platooning over time", dynamics.platoon_dynamics, "sec:spatial_metric"),
    (
        "hellinger",
        "Hellinger distance between AVs and HVs over time",
        dynamics.hellinger_dynamics,
        "sec:spatial_metric",
    ),
    ("time_space", "Time-space diagram per lane", dynamics.time_space, "fig:sumo"),
    (
        "spatial_org_gain",
        "Spatial organisation gain over time",
        mechanism.spatial_organisation_gain,
        "fig:metric_over_time",
    ),
    (
        "surplus",
        "Cooperation surplus against spatial organisation gain",
        game.surplus_vs_gain,
        "fig:surplus_metric",
    ),
)


@dataclass
class Report:
    index: Path
    files: list[Path] = field(default_factory=list)
    drawn: list[str] = field(default_factory=list)
    missing: list[tuple[str, str]] = field(default_factory=list)  # (figure key, why)


def _write(path: Path, text: str | bytes) -> Path:
    """Write a file whole, by rename: a reader never sees half of it, and an interruption
    leaves no temporary file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    try:
        partial.write_bytes(text.encode() if isinstance(text, str) else text)
        os.replace(partial, path)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    return path


def _meta_html(ctx: Context) -> str:
    row = ctx.con.execute(
        "select code_version, created_at, profile ->> 'name' from runs where run = ?", [ctx.run]
    ).fetchone()
    version, created, profile = row if row else (None, None, None)
    phases = ", ".join(f"{p} {n}" for p, n in sorted(ctx.phases.items())) or "none"
    scenarios = [
        s
        for (s,) in ctx.con.execute(
            "select distinct scenario from episodes where run = ? order by 1", [ctx.run]
        ).fetchall()
    ]
    now = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    return (
        f"<p class='meta'>Run <b>{html.escape(ctx.run)}</b> (profile "
        f"{html.escape(str(profile))}, code {html.escape(str(version))}, collected "
        f"{html.escape(str(created))}); committed episodes per phase: {html.escape(phases)}; "
        f"scenarios: {html.escape(', '.join(scenarios) or 'none')}. Report written {now}.</p>"
    )


def write_report(
    con: duckdb.DuckDBPyConnection,
    run: str,
    out: Path,
    png: bool = False,
    idm_run: str | None = None,
    episode: str | None = None,
    window: str = "equilibrium",
) -> Report:
    """Build every figure of `run` and write the report under `out/<run>/`.

    `idm_run`: the run whose single-class rings the IDM figures draw (default `run`);
    `episode`: "SCENARIO/EPISODE" of the per-episode figures (default: the first eval episode);
    `window`: the Edie cells of the game figures and the headline, "equilibrium" (each
    episode's 600 s equilibrium window, as the paper and `queries summary`) or "loaded".
    """
    if window not in WINDOWS:
        raise LookupError(f"--window {window!r}: must be one of {', '.join(WINDOWS)}")
    if idm_run is not None and idm_run != run:
        known = {r for (r,) in con.execute("select run from runs").fetchall()}
        if idm_run not in known:
            raise LookupError(
                f"--idm-run {idm_run!r}: no such run; runs: {', '.join(sorted(known))}"
            )
    ctx = Context(con, run, idm_run=idm_run, episode=episode, window=window)
    if episode is not None:
        dynamics.chosen_episode(ctx)  # a bad --episode stops here, before anything is written
    if not ctx.phases:
        runs = [r for (r,) in con.execute("select run from runs order by 1").fetchall()]
        raise LookupError(f"run {run!r} has no committed episodes; runs: {', '.join(runs)}")
    folder = Path(out) / run
    report = Report(folder / "index.html")
    sections, specs = [], {}
    for key, title, build, label in FIGURES:
        # a figure not drawn this time must not leave last time's files behind
        for suffix in (".vl.json", ".png", ".svg"):
            (folder / "figures" / f"{key}{suffix}").unlink(missing_ok=True)
        ctx.datasets.clear()
        item = build(ctx)
        sections.append((key, title, item))
        if isinstance(item, Missing):
            report.missing.append((key, str(item)))
            continue
        spec = item.chart.to_dict()
        spec["datasets"] = dict(ctx.datasets)
        spec["description"] = f"{title} (paper {label})"
        specs[key] = spec
        report.drawn.append(key)
        report.files.append(_write(folder / "figures" / f"{key}.vl.json", json.dumps(spec)))
        if png:
            import vl_convert

            image = vl_convert.vegalite_to_png(spec, scale=PNG_SCALE)
            report.files.append(_write(folder / "figures" / f"{key}.png", image))
            svg = vl_convert.vegalite_to_svg(spec)
            report.files.append(_write(folder / "figures" / f"{key}.svg", svg))
    policy, headline = headline_html(ctx)
    page = render(f"ringlake report: run {run}", policy, _meta_html(ctx), headline, sections, specs)
    report.files.append(_write(report.index, page))
    return report
