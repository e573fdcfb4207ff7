"""The paper's comparisons of simulated cells with the game: first- and second-order tables,
fundamental diagrams, the surplus regression and the IDM check against single-class rings."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import polars as pl
import polars.selectors as cs
from scipy import stats

from queries.game.fit import exact_mean, round_half_up
from queries.game.model import Game
from queries.units import VPM_MPS_TO_VPH

AV_SHARES = (25, 50, 75)
SURPLUS_LEVELS = ("cell", "step")


# ---------------------------------------------------------------------------------------------
# First- and second-order comparisons


def first_order(game: Game, drl: pl.DataFrame, baseline: pl.DataFrame, lam: float) -> pl.DataFrame:
    """Per density pair: simulated against model speeds and flows.

    `drl`, `baseline`: `density_grid`s of the eval and baseline phases. `sim_u_star_mps` is the
    baseline's all-vehicle speed (the fully mixed regime), `model_u_star_mps` the 1-pipe speed;
    class speeds and flows are DRL (`sim_`) against the benchmark at λ (`model_`). Flows are
    density × speed [veh/h/lane]; null where the simulation has no cells at the pair.
    """
    d = drl.select(
        "rho_hv",
        "rho_av",
        pl.col("n_cells").alias("n_cells_drl"),
        pl.col("u_hv_mps").alias("sim_u_hv_mps"),
        pl.col("u_av_mps").alias("sim_u_av_mps"),
    )
    b = baseline.select(
        "rho_hv",
        "rho_av",
        pl.col("n_cells").alias("n_cells_baseline"),
        pl.col("u_mps").alias("sim_u_star_mps"),
        pl.col("u_hv_mps").alias("sim_u_hv_baseline_mps"),
        pl.col("u_av_mps").alias("sim_u_av_baseline_mps"),
    )
    t = d.join(b, on=["rho_hv", "rho_av"], how="full", coalesce=True).sort("rho_hv", "rho_av")
    e = game.solve(t["rho_hv"].to_numpy().astype(float), t["rho_av"].to_numpy().astype(float), lam)
    # the model's NaN (a class absent at the pair has no speed) becomes null, as in the lake
    t = t.with_columns(
        model_u_star_mps=e.u_star_mps,
        model_u_hv_mps=e.u_hv_mps,
        model_u_av_mps=e.u_av_mps,
        model_q_hv_vph_lane=e.q_hv_vph_lane,
        model_q_av_vph_lane=e.q_av_vph_lane,
        model_q_total_vph_lane=e.q_total_vph_lane,
        model_q_one_pipe_vph_lane=e.q_one_pipe_vph_lane,
        model_surplus=e.surplus,
    ).with_columns(cs.starts_with("model_").fill_nan(None))

    def sim_flow(rho: str, speed: str) -> pl.Expr:
        # a class absent at the pair adds no flow; a pair without DRL cells has no flow at all
        return (
            pl.when(pl.col("n_cells_drl").is_null())
            .then(None)
            .when(pl.col(rho) == 0)
            .then(0.0)
            .otherwise(pl.col(rho) * pl.col(speed) * VPM_MPS_TO_VPH)
        )

    return t.with_columns(
        sim_q_hv_vph_lane=sim_flow("rho_hv", "sim_u_hv_mps"),
        sim_q_av_vph_lane=sim_flow("rho_av", "sim_u_av_mps"),
        sim_q_one_pipe_vph_lane=(pl.col("rho_hv") + pl.col("rho_av"))
        * pl.col("sim_u_star_mps")
        * VPM_MPS_TO_VPH,
    ).with_columns(
        sim_q_total_vph_lane=pl.col("sim_q_hv_vph_lane") + pl.col("sim_q_av_vph_lane"),
    )


def second_order(first: pl.DataFrame) -> pl.DataFrame:
    """Per density pair, from a `first_order` table: HV − AV differences and improvements.

    Differences: HV minus AV speed [m/s] and flow [veh/h/lane], DRL and model. Improvements over
    the fully mixed regime: simulation = DRL minus baseline class speed at the pair (and ρ_i
    times it for flow); model = 2-pipe minus 1-pipe speed.
    """
    conv = VPM_MPS_TO_VPH
    rho1, rho2 = pl.col("rho_hv"), pl.col("rho_av")
    sim_gain_hv = pl.col("sim_u_hv_mps") - pl.col("sim_u_hv_baseline_mps")
    sim_gain_av = pl.col("sim_u_av_mps") - pl.col("sim_u_av_baseline_mps")
    model_gain_hv = pl.col("model_u_hv_mps") - pl.col("model_u_star_mps")
    model_gain_av = pl.col("model_u_av_mps") - pl.col("model_u_star_mps")
    return first.select(
        "rho_hv",
        "rho_av",
        "n_cells_drl",
        "n_cells_baseline",
        sim_du_hv_av_mps=pl.col("sim_u_hv_mps") - pl.col("sim_u_av_mps"),
        model_du_hv_av_mps=pl.col("model_u_hv_mps") - pl.col("model_u_av_mps"),
        sim_dq_hv_av_vph_lane=pl.col("sim_q_hv_vph_lane") - pl.col("sim_q_av_vph_lane"),
        model_dq_hv_av_vph_lane=pl.col("model_q_hv_vph_lane") - pl.col("model_q_av_vph_lane"),
        sim_speed_gain_hv_mps=sim_gain_hv,
        model_speed_gain_hv_mps=model_gain_hv,
        sim_speed_gain_av_mps=sim_gain_av,
        model_speed_gain_av_mps=model_gain_av,
        sim_flow_gain_hv_vph_lane=rho1 * sim_gain_hv * conv,
        model_flow_gain_hv_vph_lane=rho1 * model_gain_hv * conv,
        sim_flow_gain_av_vph_lane=rho2 * sim_gain_av * conv,
        model_flow_gain_av_vph_lane=rho2 * model_gain_av * conv,
        sim_flow_gain_vph_lane=(rho1 * sim_gain_hv + rho2 * sim_gain_av) * conv,
        model_flow_gain_vph_lane=pl.col("model_q_total_vph_lane")
        - pl.col("model_q_one_pipe_vph_lane"),
    )


# ---------------------------------------------------------------------------------------------
# Fundamental diagrams


def _bins(
    density_vpm: Sequence[float], flow_vph_lane: Sequence[float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Finite cells in 1-vpm density bins (the density rounded half up): (the cells' flows
    [veh/h/lane], each bin's cells, mean density [veh/mile/lane], mean flow [veh/h/lane], bin)."""
    k = np.asarray(density_vpm, dtype=float)
    q = np.asarray(flow_vph_lane, dtype=float)
    ok = np.isfinite(k) & np.isfinite(q)
    k, q = k[ok], q[ok]
    bins = np.floor(k + 0.5).astype(np.int64)
    uniq, inverse, counts = np.unique(bins, return_inverse=True, return_counts=True)
    mean_k = np.bincount(inverse, weights=k) / counts if len(q) else np.zeros(0)
    mean_q = np.bincount(inverse, weights=q) / counts if len(q) else np.zeros(0)
    return q, counts, mean_k, mean_q, uniq


def max_flow(
    density_vpm: Sequence[float], flow_vph_lane: Sequence[float], min_cells: int = 10
) -> tuple[float | None, float | None]:
    """(largest mean flow over 1-vpm density bins with ≥ min_cells cells, largest cell flow)."""
    q, counts, _, means, _ = _bins(density_vpm, flow_vph_lane)
    if not len(q):
        return None, None
    full = counts >= min_cells
    return (float(means[full].max()) if full.any() else None), float(q.max())


def flow_bins(
    density_vpm: Sequence[float], flow_vph_lane: Sequence[float], min_cells: int = 10
) -> pl.DataFrame:
    """The bins `max_flow` takes its maximum over: per 1-vpm density bin holding ≥ min_cells
    cells, `bin_vpm`, `cells`, the cells' mean `density_vpm` [veh/mile/lane] and mean
    `flow_vph_lane` [veh/h/lane], by density."""
    _, counts, mean_k, mean_q, uniq = _bins(density_vpm, flow_vph_lane)
    full = counts >= min_cells
    return pl.DataFrame(
        {
            "bin_vpm": uniq[full],
            "cells": counts[full],
            "density_vpm": mean_k[full],
            "flow_vph_lane": mean_q[full],
        },
        schema={
            "bin_vpm": pl.Int64,
            "cells": pl.Int64,
            "density_vpm": pl.Float64,
            "flow_vph_lane": pl.Float64,
        },
    )


@dataclass(frozen=True)
class FundamentalDiagrams:
    points: pl.DataFrame  # per cell: phase, av_percent, rho_vpm, q_vph_lane
    curves: pl.DataFrame  # per share and density: the model's 1-pipe and CR flows
    gains: pl.DataFrame  # per share: maximum flows and their improvements


def fundamental_diagrams(
    game: Game,
    cells: pl.DataFrame,
    lam: float,
    shares: Sequence[int] = AV_SHARES,
    min_cells: int = 10,
    density_step_vpm: float = 0.5,
) -> FundamentalDiagrams:
    """Flow against total density per AV share: cells (DRL and baseline) and the model's curves.

    Model: along ρ2 = share·ρ, the 1-pipe flow ρ·u* and the collective-rationality flow
    Σ ρ_i·u_i at λ; its maximum-flow improvement is max(CR) − max(1-pipe). Simulation: DRL
    (eval) minus baseline maximum flow (`max_flow`), binned and raw.
    """
    points = cells.select("phase", "scenario", "av_percent", "rho_vpm", "q_vph_lane")
    jam = min(game.hv.jam_density_vpm, game.av.jam_density_vpm)
    rho = np.arange(density_step_vpm, jam, density_step_vpm)
    curves, gains = [], []
    for share in shares:
        alpha = share / 100.0
        e = game.solve((1.0 - alpha) * rho, alpha * rho, lam)
        curves.append(
            pl.DataFrame(
                {
                    "av_percent": np.full(len(rho), share),
                    "rho_vpm": rho,
                    "q_one_pipe_vph_lane": e.q_one_pipe_vph_lane,
                    "q_cr_vph_lane": e.q_total_vph_lane,
                }
            )
        )
        row: dict[str, Any] = {
            "av_percent": share,
            "model_max_one_pipe_vph_lane": float(e.q_one_pipe_vph_lane.max()),
            "model_max_cr_vph_lane": float(e.q_total_vph_lane.max()),
        }
        row["model_gain_vph_lane"] = (
            row["model_max_cr_vph_lane"] - row["model_max_one_pipe_vph_lane"]
        )
        for phase, name in (("eval", "drl"), ("baseline", "baseline")):
            p = points.filter((pl.col("av_percent") == share) & (pl.col("phase") == phase))
            binned, raw = max_flow(p["rho_vpm"].to_numpy(), p["q_vph_lane"].to_numpy(), min_cells)
            row[f"sim_max_{name}_vph_lane"] = binned
            row[f"sim_max_raw_{name}_vph_lane"] = raw
        for suffix in ("", "raw_"):
            drl, base = (
                row[f"sim_max_{suffix}drl_vph_lane"],
                row[f"sim_max_{suffix}baseline_vph_lane"],
            )
            row[f"sim_{suffix}gain_vph_lane"] = None if drl is None or base is None else drl - base
        gains.append(row)
    return FundamentalDiagrams(
        points=points, curves=pl.concat(curves), gains=pl.DataFrame(gains, infer_schema_length=None)
    )


# ---------------------------------------------------------------------------------------------
# The segregation bound: perfect segregation, from the single-class rings

NO_RINGS = "not measured: no single-class rings in the run (idm.scenarios)"
SEGREGATION_IS = (
    "a bound computed from the single-class rings (each class in lanes of its own, their flows "
    "interpolated between the rings' measured points), not a measurement of mixed traffic"
)


def single_class_diagram(
    density_vpm: Sequence[float], flow_vph_lane: Sequence[float], min_cells: int = 10
) -> tuple[np.ndarray, np.ndarray]:
    """One class's fundamental diagram from its single-class rings' cells: the origin (no
    vehicles, no flow) and the mean density [veh/mile/lane] and flow [veh/h/lane] of each of
    `flow_bins`' bins, by density; only the origin where no bin holds min_cells cells."""
    bins = flow_bins(density_vpm, flow_vph_lane, min_cells).filter(pl.col("density_vpm") > 0)
    k = np.concatenate([[0.0], bins["density_vpm"].to_numpy()])
    q = np.concatenate([[0.0], bins["flow_vph_lane"].to_numpy()])
    return k, q


@dataclass(frozen=True)
class Segregated:
    """The largest flow of perfectly segregated traffic at one AV share (`segregated_max_flow`)."""

    flow_vph_lane: float  # per lane of the ring
    density_vpm: float  # the ring's mean density per lane at the maximum [veh/mile/lane]
    lanes_av: int  # the lanes given to the AVs, of the ring's lanes
    av_density_vpm: float  # the AVs' density in their lanes [veh/mile/lane]
    hv_density_vpm: float  # the HVs' density in theirs [veh/mile/lane]
    av_flow_vph_lane: float  # per AV lane
    hv_flow_vph_lane: float  # per HV lane
    # the classes whose densest measured point bounds the maximum (it may lie beyond, where
    # nothing was measured); empty when the maximum lies inside both measured ranges
    edge: tuple[str, ...]


def segregated_max_flow(
    av_share: float,
    lanes: int,
    av: tuple[Sequence[float], Sequence[float]],
    hv: tuple[Sequence[float], Sequence[float]],
) -> Segregated | None:
    """The largest flow per lane [veh/h/lane] with each class in lanes of its own.

    `av`, `hv`: each class's fundamental diagram, (density [veh/mile/lane], flow [veh/h/lane])
    by increasing density, read piecewise-linearly between its points and never beyond them.
    With L of the `lanes` lanes given to the AVs (L = 1 .. lanes − 1: at 0 < `av_share` < 1
    neither class can go without a lane) and mean density k per lane, the AVs run at
    share·k·lanes/L in their lanes, the HVs at (1 − share)·k·lanes/(lanes − L) in theirs, and
    the flow per lane is (L·q_AV + (lanes − L)·q_HV)/lanes. That is piecewise-linear in k, so
    its maximum over k lies at a point of either diagram, or at an end of the range of k both
    diagrams cover: those are the candidates, for every L. None when no L leaves both classes
    inside their measured ranges at any k.
    """
    if not 0.0 < av_share < 1.0:
        raise ValueError(f"av_share = {av_share}: must be in (0, 1)")
    av_k, av_q = (np.asarray(a, dtype=float) for a in av)
    hv_k, hv_q = (np.asarray(a, dtype=float) for a in hv)
    if len(av_k) < 2 or len(hv_k) < 2:
        return None
    best: Segregated | None = None
    for lanes_av in range(1, lanes):
        a = av_share * lanes / lanes_av  # AV density in their lanes per unit of k
        h = (1.0 - av_share) * lanes / (lanes - lanes_av)
        lo = max(av_k[0] / a, hv_k[0] / h)
        hi = min(av_k[-1] / a, hv_k[-1] / h)
        if lo > hi:
            continue
        k = np.unique(np.concatenate([av_k / a, hv_k / h, [lo, hi]]))
        k = k[(k >= lo) & (k <= hi)]
        q_av = np.interp(a * k, av_k, av_q)
        q_hv = np.interp(h * k, hv_k, hv_q)
        flow = (lanes_av * q_av + (lanes - lanes_av) * q_hv) / lanes
        i = int(np.argmax(flow))  # the first of equal maxima: the smallest density
        if best is not None and not flow[i] > best.flow_vph_lane:
            continue  # an equal flow with more AV lanes: keep the first
        at_hi = np.isclose(k[i], hi, rtol=1e-12, atol=0.0)
        edge = tuple(
            cls
            for cls, x, top in (("AV", a * k[i], av_k[-1]), ("HV", h * k[i], hv_k[-1]))
            if at_hi and np.isclose(x, top, rtol=1e-9, atol=0.0)
        )
        best = Segregated(
            flow_vph_lane=float(flow[i]),
            density_vpm=float(k[i]),
            lanes_av=lanes_av,
            av_density_vpm=float(a * k[i]),
            hv_density_vpm=float(h * k[i]),
            av_flow_vph_lane=float(q_av[i]),
            hv_flow_vph_lane=float(q_hv[i]),
            edge=edge,
        )
    return best


@dataclass(frozen=True)
class SegregationBound:
    diagrams: pl.DataFrame  # per class and density bin of its single-class rings (flow_bins)
    bounds: pl.DataFrame  # per AV share: the segregated and no-control maxima, their difference


def segregation_bounds(
    rings: pl.DataFrame,
    cells: pl.DataFrame,
    shares: Sequence[int],
    lanes: int,
    min_cells: int = 10,
) -> SegregationBound:
    """Per AV share [%]: perfect segregation's maximum flow, from the single-class rings, less
    the no-control maximum flow of the share's mixed rings [veh/h/lane].

    `rings`: the `single_class_fd` cells (`cls`, `density_vpm_lane`, `flow_vph_lane`); each
    class's diagram is `single_class_diagram` of its cells. `cells`: the benchmark's cells,
    whose baseline cells at the share give the no-control maximum by `max_flow`, the figure the
    max-flow gain subtracts, so that the two are comparable. A share whose bound cannot be
    formed says why in `not_measured` and has no figures.
    """
    diagrams, points = [], {}
    for cls in ("HV", "AV"):
        c = rings.filter(pl.col("cls") == cls)
        bins = flow_bins(c["density_vpm_lane"].to_numpy(), c["flow_vph_lane"].to_numpy(), min_cells)
        diagrams.append(bins.select(pl.lit(cls).alias("cls"), pl.all()))
        points[cls] = single_class_diagram(
            c["density_vpm_lane"].to_numpy(), c["flow_vph_lane"].to_numpy(), min_cells
        )
    short = [cls for cls in ("AV", "HV") if len(points[cls][0]) < 2]
    rows = []
    for share in sorted(set(shares)):
        base = cells.filter((pl.col("phase") == "baseline") & (pl.col("av_percent") == share))
        baseline, _ = max_flow(base["rho_vpm"].to_numpy(), base["q_vph_lane"].to_numpy(), min_cells)
        seg = (
            None if short else segregated_max_flow(share / 100.0, lanes, points["AV"], points["HV"])
        )
        if rings.is_empty():
            why = NO_RINGS
        elif short:
            why = (
                f"not measured: no {' or '.join(short)} single-class ring in the run with a 1 "
                f"veh/mile/lane density bin of {min_cells} cells (idm.scenarios)"
            )
        elif seg is None:
            why = "not measured: no lane split keeps both classes inside their measured densities"
        elif baseline is None:
            why = (
                f"not measured: no no-control maximum flow at {share}% AV (no 1 veh/mile/lane "
                f"density bin of {min_cells} baseline cells)"
            )
        else:
            why = None
        row: dict[str, Any] = {
            "av_percent": share,
            "lanes": lanes,
            "segregated_max_vph_lane": seg.flow_vph_lane if seg else None,
            "baseline_max_vph_lane": baseline,
            "bound_vph_lane": None if why else seg.flow_vph_lane - baseline,
            "lanes_av": seg.lanes_av if seg else None,
            "density_vpm": seg.density_vpm if seg else None,
            "av_density_vpm": seg.av_density_vpm if seg else None,
            "hv_density_vpm": seg.hv_density_vpm if seg else None,
            "av_flow_vph_lane": seg.av_flow_vph_lane if seg else None,
            "hv_flow_vph_lane": seg.hv_flow_vph_lane if seg else None,
            "at_edge": " and ".join(seg.edge) if seg and seg.edge else None,
            "not_measured": why,
        }
        rows.append(row)
    schema = {
        "av_percent": pl.Int64,
        "lanes": pl.Int64,
        "segregated_max_vph_lane": pl.Float64,
        "baseline_max_vph_lane": pl.Float64,
        "bound_vph_lane": pl.Float64,
        "lanes_av": pl.Int64,
        "density_vpm": pl.Float64,
        "av_density_vpm": pl.Float64,
        "hv_density_vpm": pl.Float64,
        "av_flow_vph_lane": pl.Float64,
        "hv_flow_vph_lane": pl.Float64,
        "at_edge": pl.String,
        "not_measured": pl.String,
    }
    return SegregationBound(diagrams=pl.concat(diagrams), bounds=pl.DataFrame(rows, schema=schema))


# ---------------------------------------------------------------------------------------------
# Surplus against spatial organisation


@dataclass(frozen=True)
class Regression:
    """y = slope·x + intercept by least squares, with the slope's two-sided p-value."""

    slope: float
    intercept: float
    p_value: float
    r: float
    n: int

    def to_dict(self) -> dict[str, Any]:
        return {
            "slope": self.slope,
            "intercept": self.intercept,
            "p_value": self.p_value,
            "r": self.r,
            "n": self.n,
        }


def regress(x: Sequence[float], y: Sequence[float]) -> Regression:
    """Ordinary least squares of y on x (scipy's linregress), over the finite pairs."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3:
        raise ValueError(f"{int(ok.sum())} points: a regression needs at least 3")
    res = stats.linregress(x[ok], y[ok])
    return Regression(
        slope=float(res.slope),
        intercept=float(res.intercept),
        p_value=float(res.pvalue),
        r=float(res.rvalue),
        n=int(ok.sum()),
    )


def surplus_points(game: Game, cells: pl.DataFrame, gains: pl.DataFrame) -> pl.DataFrame:
    """Per eval cell: the predicted surplus [%] at its rounded class densities, and the gain.

    `gains`: `load_cell_gains`, the episode's mean gain over the cell's steps.
    """
    drl = cells.filter(pl.col("phase") == "eval").with_columns(
        rho_hv=round_half_up("rho_hv_vpm"), rho_av=round_half_up("rho_av_vpm")
    )
    drl = drl.filter((pl.col("rho_hv") >= 1) & (pl.col("rho_av") >= 1))
    joined = drl.join(
        gains, on=["run", "scenario", "episode", "t0_s"], how="inner", maintain_order="left"
    )  # the cells' order (the relation's), so that the regression's sums run in one order
    e = game.solve(joined["rho_hv"].to_numpy(), joined["rho_av"].to_numpy())
    return joined.select(
        "scenario", "episode", "section", "t0_s", "rho_hv", "rho_av", "rho_vpm", "gain"
    ).with_columns(surplus_pct=100.0 * e.surplus)


def surplus_points_by_step(game: Game, step_gains: pl.DataFrame) -> pl.DataFrame:
    """Per eval step: the surplus [%] at the ring's class densities (fixed per scenario on a
    closed ring) and the gain at that step. `step_gains`: `load_step_gains`."""
    e = game.solve(step_gains["rho_hv_vpm"].to_numpy(), step_gains["rho_av_vpm"].to_numpy())
    return step_gains.with_columns(
        rho_vpm=pl.col("rho_hv_vpm") + pl.col("rho_av_vpm"), surplus_pct=100.0 * e.surplus
    )


# ---------------------------------------------------------------------------------------------
# The IDM check against single-class rings


def idm_points(game: Game, cells: pl.DataFrame) -> pl.DataFrame:
    """Baseline cells of single-class scenarios (AV share 0 % or 100 %) beside the class's u_i(k).

    One row per cell: `cls`, `scenario`, `rho_vpm`, the simulated `u_mps` and `model_u_mps`
    (the paper's figure of the IDM fit per class); empty without such scenarios.
    """
    parts = []
    for cls, share, nominal in (("HV", 0, game.hv), ("AV", 100, game.av)):
        c = cells.filter(
            (pl.col("phase") == "baseline")
            & (pl.col("av_percent") == share)
            & pl.col("u_mps").is_not_null()
        )
        parts.append(
            c.select(
                pl.lit(cls).alias("cls"), "scenario", "episode", "rho_vpm", "u_mps"
            ).with_columns(model_u_mps=pl.Series(nominal.speed_mps(c["rho_vpm"].to_numpy())))
        )
    return pl.concat(parts)


def idm_check(points: pl.DataFrame) -> pl.DataFrame:
    """Per class, from `idm_points`: cells, mean error (simulated − model) and MAE [m/s]."""
    err = pl.col("u_mps") - pl.col("model_u_mps")
    return (
        points.group_by("cls")
        .agg(cells=pl.len(), mean_error_mps=exact_mean(err), mae_mps=exact_mean(err.abs()))
        .sort("cls", descending=True)
    )


def idm_check_by_density(points: pl.DataFrame) -> pl.DataFrame:
    """Per class and single-class ring, from `idm_points`: the ring's nominal density
    [veh/mile/lane] (its scenario name), cells, episodes, the cells' mean measured density
    [veh/mile/lane], mean simulated and model speeds, mean error (simulated − model) and MAE
    [m/s]. The model's speed is taken at each cell's own density, then averaged."""
    err = pl.col("u_mps") - pl.col("model_u_mps")
    return (
        points.with_columns(
            density_vpm=pl.col("scenario").str.extract(r"^d([0-9]+)_", 1).cast(pl.Int64)
        )
        .group_by("cls", "scenario", "density_vpm")
        .agg(
            cells=pl.len(),
            episodes=pl.col("episode").n_unique(),
            rho_vpm=exact_mean("rho_vpm"),
            u_mps=exact_mean("u_mps"),
            model_u_mps=exact_mean("model_u_mps"),
            mean_error_mps=exact_mean(err),
            mae_mps=exact_mean(err.abs()),
        )
        .sort(["cls", "density_vpm", "scenario"], descending=[True, False, False])
    )


def nominal_curves(game: Game, step_vpm: float = 0.5) -> pl.DataFrame:
    """u_i(k) per class from 0 to the jam density, for drawing beside `idm_points`."""
    parts = []
    for cls, nominal in (("HV", game.hv), ("AV", game.av)):
        k = np.arange(0.0, nominal.jam_density_vpm + step_vpm, step_vpm)
        parts.append(pl.DataFrame({"cls": cls, "rho_vpm": k, "u_mps": nominal.speed_mps(k)}))
    return pl.concat(parts)
