"""The density grid of simulated cells and the fit of the surplus split λ to it."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import polars as pl
from scipy.optimize import minimize_scalar

from queries.game.model import Game
from queries.units import MPS_PER_MPH

DEFAULT_WEIGHTS = (0.5, 0.5)


def round_half_up(col: str) -> pl.Expr:
    return (pl.col(col) + 0.5).floor().cast(pl.Int64)


def exact_mean(values: str | pl.Expr) -> pl.Expr:
    """The mean of a group's non-null `values` (a column or an expression), whatever their
    order: polars' grouped mean sums in the order its threads deliver the rows, so its last
    digits vary from run to run; the sorted values' sum does not."""
    expr = pl.col(values) if isinstance(values, str) else values
    return expr.drop_nulls().sort().mean()


def density_grid(cells: pl.DataFrame, phase: str) -> pl.DataFrame:
    """Mean class and all-vehicle speeds per rounded class-density pair (ρ1 = HV, ρ2 = AV)."""
    return (
        cells.filter(pl.col("phase") == phase)
        .with_columns(rho_hv=round_half_up("rho_hv_vpm"), rho_av=round_half_up("rho_av_vpm"))
        .group_by("rho_hv", "rho_av")
        .agg(
            n_cells=pl.len(),
            u_hv_mps=exact_mean("u_hv_mps"),
            u_av_mps=exact_mean("u_av_mps"),
            u_mps=exact_mean("u_mps"),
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
