"""The paper's comparisons of the DRL results with the bargaining game, fed by query results.

The measurements come from the lake's relations (`edie_cells`, `equilibrium`, `pareto`,
`spatial_org_gain`); the model from `queries.game`, built with the run's own parameters. The
pure parts (λ fit, regression, maximum flow, the tables) take arrays and DataFrames, so they are
tested on planted data; `load_cells` and `summary` read a lake.

Choices where the paper is silent (also in the closing note of issue 5):

- Data: Edie cells (250 m × 8 s) of the eval (DRL) and baseline phases that start at or after the
  100 s loading period (`window="loaded"`); `window="equilibrium"` keeps only cells inside each
  episode's equilibrium window instead (episodes that never settle drop out).
- Density pairs: each cell's class densities rounded half up to whole veh/mile/lane; ū_i is the
  plain mean of the cells' class speeds (ttd/tts) at a pair; the λ fit, like the paper's sum,
  uses the pairs with both densities ≥ 1; w = (0.5, 0.5), which reproduces the paper's weighted
  MAE as the mean of the two class MAEs.
- Simulated flows on the grid are density × mean speed, as the paper computes them.
- Maximum flow on a fundamental diagram: the largest mean flow over 1 veh/mile/lane density
  bins holding at least `min_cells` cells (robust to single noisy cells); the plain largest cell
  flow is reported beside it.
- Surplus against spatial organisation gain: one point per eval Edie cell: the surplus (%) at
  the cell's rounded class densities, against the mean `spatial_org_gain.gain` of the same
  episode over the cell's steps (`surplus_level="step"`: one point per eval step instead, the
  surplus at the ring's class densities, which a closed ring fixes per scenario).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import duckdb
import numpy as np
import polars as pl
import polars.selectors as cs
from scipy import stats
from scipy.optimize import minimize_scalar

from queries.game import VPM_MPS_TO_VPH, Game, V0Treatment, game_from_profile

MPS_PER_MPH = 0.44704
DEFAULT_WEIGHTS = (0.5, 0.5)
WINDOWS = ("loaded", "equilibrium")
AV_SHARES = (25, 50, 75)

# The paper's headline figures, set beside ours in `summary`.
PAPER = {
    "lambda": 0.6484,
    "mae_hv": 3.50,
    "mae_av": 2.70,
    "mae_weighted": 3.10,
    "max_flow_gain_vph_lane": {25: 90.0, 50: 130.0, 75: 98.0},
    "pareto_min_tau": {"HV": 0.01, "AV": 0.04, "both": 0.04},  # AV: implied by HV and both
    "regression": {"slope": 2.34, "intercept": 3.18, "p_value": 0.0, "r": 0.53},
}


# ---------------------------------------------------------------------------------------------
# Reading the lake


def _frame(con: duckdb.DuckDBPyConnection, sql: str, params: dict[str, Any]) -> pl.DataFrame:
    return pl.from_arrow(con.sql(sql, params=params).to_arrow_table())


def run_game(con: duckdb.DuckDBPyConnection, run: str, v0: V0Treatment = "mean") -> Game:
    """The benchmark with the run's parameters, from its profile snapshot."""
    rows = con.sql("select profile from runs where run = $run", params={"run": run}).fetchall()
    if not rows:
        raise LookupError(f"run {run!r}: not in the lake")
    profile = json.loads(rows[0][0]) if isinstance(rows[0][0], str) else rows[0][0]
    return game_from_profile(profile, v0=v0)


_CELLS_SQL = """
with cells as (
    select *
    from edie_cells(dx_m := $dx_m, dt_s := $dt_s)
    where run = $run and phase in ('eval', 'baseline') and t0_s >= $from_s
),

windows as (
    -- one reference per phase of the cells: an equality on phase reaches every scan inside
    -- `equilibrium`, so neither computes the train phase (which it would from steps)
    select
        run,
        phase,
        scenario,
        episode,
        window_start_s,
        window_end_s
    from equilibrium()
    where run = $run and phase = 'eval'
    union all
    select
        run,
        phase,
        scenario,
        episode,
        window_start_s,
        window_end_s
    from equilibrium()
    where run = $run and phase = 'baseline'
),

kept as (
    select c.*
    from cells as c
    left join windows as w using (run, phase, scenario, episode)
    where
        $window = 'loaded'
        or (c.t0_s >= w.window_start_s and c.t0_s + $dt_s <= w.window_end_s)
),

final as (
    select
        run,
        phase,
        scenario,
        cast(regexp_extract(scenario, '_av([0-9]+)$', 1) as integer) as av_percent,
        episode,
        section,
        t0_s,
        max(density_vpm_lane) filter (where cls = 'HV') as rho_hv_vpm,
        max(density_vpm_lane) filter (where cls = 'AV') as rho_av_vpm,
        max(density_vpm_lane) filter (where cls = 'ALL') as rho_vpm,
        max(speed_mps) filter (where cls = 'HV') as u_hv_mps,
        max(speed_mps) filter (where cls = 'AV') as u_av_mps,
        max(speed_mps) filter (where cls = 'ALL') as u_mps,
        max(flow_vph_lane) filter (where cls = 'ALL') as q_vph_lane
    from kept
    group by all
)

select * from final order by all
"""


def load_cells(
    con: duckdb.DuckDBPyConnection,
    run: str,
    *,
    dx_m: float = 250.0,
    dt_s: float = 8.0,
    from_s: float = 100.0,
    window: str = "loaded",
) -> pl.DataFrame:
    """Per eval or baseline Edie cell: class densities [vpm], speeds [m/s], flow [veh/h/lane]."""
    if window not in WINDOWS:
        raise ValueError(f"window = {window!r}: must be one of {', '.join(WINDOWS)}")
    params = {"run": run, "dx_m": dx_m, "dt_s": dt_s, "from_s": from_s, "window": window}
    return _frame(con, _CELLS_SQL, params)


_GAIN_SQL = """
with gains as (
    select
        g.run,
        g.scenario,
        g.episode,
        floor((g.t - e.step_s / 2) / $dt_s) * $dt_s as t0_s,
        g.gain
    from spatial_org_gain() as g
    inner join episodes as e using (run, phase, scenario, episode)
    where g.run = $run and g.t >= $from_s
),

final as (
    select
        run,
        scenario,
        episode,
        t0_s,
        avg(gain) as gain,
        count(*) as n_steps
    from gains
    group by all
)

select * from final order by all
"""


def load_cell_gains(
    con: duckdb.DuckDBPyConnection, run: str, *, dt_s: float = 8.0, from_s: float = 100.0
) -> pl.DataFrame:
    """Mean spatial organisation gain per eval episode and Edie interval (the cell's steps)."""
    return _frame(con, _GAIN_SQL, {"run": run, "dt_s": dt_s, "from_s": from_s})


_STEP_GAIN_SQL = """
with gains as (
    select
        run,
        scenario,
        episode,
        t,
        gain
    from spatial_org_gain()
    where run = $run and t >= $from_s
),

densities as (
    select
        e.run,
        e.scenario,
        e.episode,
        (e.n_vehicles - e.n_av) / (c.lanes * c.ring_m) * 1609.344 as rho_hv_vpm,
        e.n_av / (c.lanes * c.ring_m) * 1609.344 as rho_av_vpm
    from episodes as e
    inner join config as c using (run)
    where e.run = $run and e.phase = 'eval'
),

final as (
    select
        g.run,
        g.scenario,
        g.episode,
        g.t,
        d.rho_hv_vpm,
        d.rho_av_vpm,
        g.gain
    from gains as g
    inner join densities as d using (run, scenario, episode)
)

select * from final order by all
"""


def load_step_gains(
    con: duckdb.DuckDBPyConnection, run: str, *, from_s: float = 100.0
) -> pl.DataFrame:
    """Spatial organisation gain per eval episode and step, with the ring's class densities."""
    return _frame(con, _STEP_GAIN_SQL, {"run": run, "from_s": from_s})


def pareto_min_tau(con: duckdb.DuckDBPyConnection, run: str) -> dict[str, Any]:
    """The smallest tolerance τ of `pareto()` at which every judged scenario passes, per class.

    A scenario is judged when some eval episode reached equilibrium (its verdicts are not
    null); None where no τ of the relation suffices or nothing could be judged.
    """
    rows = _frame(
        con,
        "select scenario, tau, av_ok, hv_ok, pareto_efficient from pareto() where run = $run",
        {"run": run},
    )
    judged = rows.filter(pl.col("pareto_efficient").is_not_null())
    out: dict[str, Any] = {
        "n_scenarios": rows["scenario"].n_unique(),
        "n_judged": judged["scenario"].n_unique(),
    }
    for key, column in (("AV", "av_ok"), ("HV", "hv_ok"), ("both", "pareto_efficient")):
        if judged.is_empty():
            out[key] = None
            continue
        per_tau = judged.group_by("tau").agg(pl.col(column).all()).filter(pl.col(column))
        out[key] = float(per_tau["tau"].min()) if not per_tau.is_empty() else None
    return out


# ---------------------------------------------------------------------------------------------
# The density grid and the λ fit


def _round_half_up(col: str) -> pl.Expr:
    return (pl.col(col) + 0.5).floor().cast(pl.Int64)


def density_grid(cells: pl.DataFrame, phase: str) -> pl.DataFrame:
    """Mean class and all-vehicle speeds per rounded class-density pair (ρ1 = HV, ρ2 = AV)."""
    return (
        cells.filter(pl.col("phase") == phase)
        .with_columns(rho_hv=_round_half_up("rho_hv_vpm"), rho_av=_round_half_up("rho_av_vpm"))
        .group_by("rho_hv", "rho_av")
        .agg(
            n_cells=pl.len(),
            u_hv_mps=pl.col("u_hv_mps").mean(),
            u_av_mps=pl.col("u_av_mps").mean(),
            u_mps=pl.col("u_mps").mean(),
        )
        .sort("rho_hv", "rho_av")
    )


@dataclass(frozen=True)
class LambdaFit:
    """λ* and its errors; `curve_*` is the loss over λ ∈ [0, 1]."""

    lam: float
    loss: float
    mae_hv_mps: float
    mae_av_mps: float
    mae_weighted_mps: float
    pairs: int
    curve_lam: np.ndarray
    curve_loss: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        return {
            "lam": self.lam,
            "loss": self.loss,
            "mae_hv_mps": self.mae_hv_mps,
            "mae_av_mps": self.mae_av_mps,
            "mae_weighted_mps": self.mae_weighted_mps,
            "mae_hv_mph": self.mae_hv_mps / MPS_PER_MPH,
            "mae_av_mph": self.mae_av_mps / MPS_PER_MPH,
            "mae_weighted_mph": self.mae_weighted_mps / MPS_PER_MPH,
            "pairs": self.pairs,
            # the loss curve every 0.05 in λ (`curve()` has the whole grid)
            "loss_curve": [
                [float(lam), float(loss)]
                for lam, loss in zip(self.curve_lam, self.curve_loss, strict=True)
                if abs(lam * 20 - round(lam * 20)) < 1e-9
            ],
        }

    def curve(self) -> pl.DataFrame:
        return pl.DataFrame({"lam": self.curve_lam, "loss": self.curve_loss})


def lambda_loss(
    game: Game,
    rho_hv_vpm: np.ndarray,
    rho_av_vpm: np.ndarray,
    u_hv_mps: np.ndarray,
    u_av_mps: np.ndarray,
    lam: np.ndarray,
    weights: tuple[float, float] = DEFAULT_WEIGHTS,
) -> np.ndarray:
    """L(λ) = Σ_pairs [Σ_i w_i·|ū_i − û_i(λ)|]² for each λ of `lam` [(m/s)²]."""
    lam = np.atleast_1d(np.asarray(lam, dtype=float))
    e = game.solve(rho_hv_vpm[None, :], rho_av_vpm[None, :], lam[:, None])
    err = weights[0] * np.abs(u_hv_mps - e.u_hv_mps) + weights[1] * np.abs(u_av_mps - e.u_av_mps)
    return (err**2).sum(axis=1)


def fit_lambda(
    game: Game,
    rho_hv_vpm: Sequence[float],
    rho_av_vpm: Sequence[float],
    u_hv_mps: Sequence[float],
    u_av_mps: Sequence[float],
    weights: tuple[float, float] = DEFAULT_WEIGHTS,
    steps: int = 1001,
) -> LambdaFit:
    """λ* = argmin over [0, 1] of `lambda_loss`: a grid of `steps` values, then Brent's method
    within one grid step of the grid's best. Pairs need both densities ≥ 1 and both speeds."""
    r1, r2, u1, u2 = (
        np.asarray(x, dtype=float) for x in (rho_hv_vpm, rho_av_vpm, u_hv_mps, u_av_mps)
    )
    keep = (r1 >= 1) & (r2 >= 1) & np.isfinite(u1) & np.isfinite(u2)
    r1, r2, u1, u2 = r1[keep], r2[keep], u1[keep], u2[keep]
    if not keep.any():
        raise ValueError("no density pair with both classes present to fit λ on")
    grid = np.linspace(0.0, 1.0, steps)
    curve = lambda_loss(game, r1, r2, u1, u2, grid, weights)
    best = int(np.argmin(curve))
    step = 1.0 / (steps - 1)
    lo, hi = max(0.0, grid[best] - step), min(1.0, grid[best] + step)
    res = minimize_scalar(
        lambda x: float(lambda_loss(game, r1, r2, u1, u2, np.array([x]), weights)[0]),
        bounds=(lo, hi),
        method="bounded",
        options={"xatol": 1e-7},
    )
    lam, loss = (
        (float(res.x), float(res.fun)) if res.fun <= curve[best] else (grid[best], curve[best])
    )
    e = game.solve(r1, r2, lam)
    mae1 = float(np.mean(np.abs(u1 - e.u_hv_mps)))
    mae2 = float(np.mean(np.abs(u2 - e.u_av_mps)))
    return LambdaFit(
        lam=lam,
        loss=float(loss),
        mae_hv_mps=mae1,
        mae_av_mps=mae2,
        mae_weighted_mps=weights[0] * mae1 + weights[1] * mae2,
        pairs=int(keep.sum()),
        curve_lam=grid,
        curve_loss=curve,
    )


def fit_lambda_on_grid(game: Game, grid: pl.DataFrame, **kwargs: Any) -> LambdaFit:
    """`fit_lambda` on a `density_grid` of the eval phase."""
    return fit_lambda(
        game,
        grid["rho_hv"].to_numpy(),
        grid["rho_av"].to_numpy(),
        grid["u_hv_mps"].to_numpy(),
        grid["u_av_mps"].to_numpy(),
        **kwargs,
    )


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


def max_flow(
    density_vpm: Sequence[float], flow_vph_lane: Sequence[float], min_cells: int = 10
) -> tuple[float | None, float | None]:
    """(largest mean flow over 1-vpm density bins with ≥ min_cells cells, largest cell flow)."""
    k = np.asarray(density_vpm, dtype=float)
    q = np.asarray(flow_vph_lane, dtype=float)
    ok = np.isfinite(k) & np.isfinite(q)
    k, q = k[ok], q[ok]
    if not len(q):
        return None, None
    bins = np.floor(k + 0.5).astype(np.int64)
    uniq, inverse, counts = np.unique(bins, return_inverse=True, return_counts=True)
    means = np.bincount(inverse, weights=q) / counts
    full = counts >= min_cells
    return (float(means[full].max()) if full.any() else None), float(q.max())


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


SURPLUS_LEVELS = ("cell", "step")


def surplus_points(game: Game, cells: pl.DataFrame, gains: pl.DataFrame) -> pl.DataFrame:
    """Per eval cell: the predicted surplus [%] at its rounded class densities, and the gain.

    `gains`: `load_cell_gains`, the episode's mean gain over the cell's steps.
    """
    drl = cells.filter(pl.col("phase") == "eval").with_columns(
        rho_hv=_round_half_up("rho_hv_vpm"), rho_av=_round_half_up("rho_av_vpm")
    )
    drl = drl.filter((pl.col("rho_hv") >= 1) & (pl.col("rho_av") >= 1))
    joined = drl.join(gains, on=["run", "scenario", "episode", "t0_s"], how="inner")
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
        .agg(cells=pl.len(), mean_error_mps=err.mean(), mae_mps=err.abs().mean())
        .sort("cls", descending=True)
    )


def nominal_curves(game: Game, step_vpm: float = 0.5) -> pl.DataFrame:
    """u_i(k) per class from 0 to the jam density, for drawing beside `idm_points`."""
    parts = []
    for cls, nominal in (("HV", game.hv), ("AV", game.av)):
        k = np.arange(0.0, nominal.jam_density_vpm + step_vpm, step_vpm)
        parts.append(pl.DataFrame({"cls": cls, "rho_vpm": k, "u_mps": nominal.speed_mps(k)}))
    return pl.concat(parts)


# ---------------------------------------------------------------------------------------------
# Everything at once


@dataclass(frozen=True)
class Benchmark:
    """All comparisons for one run: the tables the report draws and the headline figures."""

    run: str
    game: Game
    cells: pl.DataFrame
    fit: LambdaFit | None
    first_order: pl.DataFrame
    second_order: pl.DataFrame
    fundamental: FundamentalDiagrams
    surplus: pl.DataFrame
    regression: Regression | None
    pareto: dict[str, Any]
    idm_points: pl.DataFrame
    window: str
    surplus_level: str

    @property
    def idm(self) -> pl.DataFrame:
        return idm_check(self.idm_points)


def benchmark(
    con: duckdb.DuckDBPyConnection,
    run: str,
    *,
    window: str = "loaded",
    v0: V0Treatment = "mean",
    weights: tuple[float, float] = DEFAULT_WEIGHTS,
    min_cells: int = 10,
    idm_run: str | None = None,
    surplus_level: str = "cell",
) -> Benchmark:
    """Run every comparison of the paper's game section on one run of the lake.

    The IDM check uses the single-class baseline scenarios of `idm_run` (default: `run`); the
    surplus regression has one point per eval Edie cell (`surplus_level="cell"`) or per eval
    step at the ring's class densities (`"step"`).
    """
    game = run_game(con, run, v0)
    cells = load_cells(con, run, window=window)
    idm_cells = cells if idm_run in (None, run) else load_cells(con, idm_run)
    drl, base = density_grid(cells, "eval"), density_grid(cells, "baseline")
    try:
        fit = fit_lambda_on_grid(game, drl, weights=weights)
    except ValueError:
        fit = None
    lam = fit.lam if fit is not None else PAPER["lambda"]
    first = first_order(game, drl, base, lam)
    if surplus_level == "cell":
        surplus = surplus_points(game, cells, load_cell_gains(con, run))
    elif surplus_level == "step":
        surplus = surplus_points_by_step(game, load_step_gains(con, run))
    else:
        raise ValueError(
            f"surplus_level = {surplus_level!r}: must be one of {', '.join(SURPLUS_LEVELS)}"
        )
    try:
        regression = regress(surplus["gain"].to_numpy(), surplus["surplus_pct"].to_numpy())
    except ValueError:
        regression = None
    return Benchmark(
        run=run,
        game=game,
        cells=cells,
        fit=fit,
        first_order=first,
        second_order=second_order(first),
        fundamental=fundamental_diagrams(game, cells, lam, min_cells=min_cells),
        surplus=surplus,
        regression=regression,
        pareto=pareto_min_tau(con, run),
        idm_points=idm_points(game, idm_cells),
        window=window,
        surplus_level=surplus_level,
    )


def _clean(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_clean(v) for v in value]
    return value


def headline(b: Benchmark) -> dict[str, Any]:
    """The headline figures of a `Benchmark` as one JSON-ready object, the paper's beside them."""
    gains = {
        str(row["av_percent"]): {
            "sim_binned": row["sim_gain_vph_lane"],
            "sim_raw": row["sim_raw_gain_vph_lane"],
            "model": row["model_gain_vph_lane"],
            "sim_max_drl": row["sim_max_drl_vph_lane"],
            "sim_max_baseline": row["sim_max_baseline_vph_lane"],
            "paper": PAPER["max_flow_gain_vph_lane"][row["av_percent"]],
        }
        for row in b.fundamental.gains.iter_rows(named=True)
        if (b.cells["av_percent"] == row["av_percent"]).any()
    }
    return _clean(
        {
            "run": b.run,
            "window": b.window,
            "surplus_level": b.surplus_level,
            "v0": b.game.hv.v0,
            "scaling_b": list(b.game.b),
            "cells": {p: int((b.cells["phase"] == p).sum()) for p in ("eval", "baseline")},
            "lambda": b.fit.to_dict() if b.fit is not None else None,
            "max_flow_gain_vph_lane": gains,
            "pareto_min_tau": b.pareto,
            "surplus_vs_gain": b.regression.to_dict() if b.regression is not None else None,
            "idm_check": b.idm.to_dicts(),
            "paper": {
                "lambda": PAPER["lambda"],
                "mae": [PAPER["mae_hv"], PAPER["mae_av"], PAPER["mae_weighted"]],
                "max_flow_gain_vph_lane": {
                    str(k): v for k, v in PAPER["max_flow_gain_vph_lane"].items()
                },
                "pareto_min_tau": PAPER["pareto_min_tau"],
                "surplus_vs_gain": PAPER["regression"],
            },
        }
    )


def summary(lake: Path, run: str, **kwargs: Any) -> dict[str, Any]:
    """`headline(benchmark(...))` on a lake's catalog."""
    from lake.catalog import connect

    with connect(lake) as con:
        return headline(benchmark(con, run, **kwargs))
