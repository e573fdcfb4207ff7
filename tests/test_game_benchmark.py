"""The comparisons with the game: λ fit, tables, fundamental diagrams, regression, Pareto τ."""

from __future__ import annotations

import json
import re

import numpy as np
import polars as pl
import pytest
from conftest import run_cli

from queries.game.compare import (
    NO_RINGS,
    first_order,
    fundamental_diagrams,
    idm_check,
    idm_points,
    max_flow,
    nominal_curves,
    regress,
    second_order,
    surplus_points,
    surplus_points_by_step,
)
from queries.game.data import load_cells
from queries.game.fit import density_grid, fit_lambda, lambda_loss
from queries.game.headline import pareto_verdict
from queries.game.model import default_game
from queries.units import VPM_MPS_TO_VPH

GAME = default_game()
R1, R2 = (a.ravel() for a in np.meshgrid(np.arange(1.0, 41.0), np.arange(1.0, 41.0)))


def test_lambda_fit_recovers_a_planted_split_exactly_without_noise() -> None:
    e = GAME.solve(R1, R2, 0.37)
    fit = fit_lambda(GAME, R1, R2, e.u_hv_mps, e.u_av_mps)
    assert fit.lam == pytest.approx(0.37, abs=1e-4)
    assert fit.mae_hv_mps < 1e-3 and fit.mae_av_mps < 1e-3
    assert fit.pairs == len(R1)
    assert fit.curve_lam[0] == 0.0 and fit.curve_lam[-1] == 1.0
    assert fit.loss <= fit.curve_loss.min() + 1e-12
    curve = fit.to_dict()["loss_curve"]
    assert len(curve) == 21 and curve[0][0] == 0.0 and curve[-1][0] == 1.0


@pytest.mark.parametrize("planted", [0.15, 0.6484, 0.9])
def test_lambda_fit_recovers_a_planted_split_under_noise(planted: float) -> None:
    rng = np.random.default_rng(5)
    e = GAME.solve(R1, R2, planted)
    noise_mps = 0.3
    u1 = e.u_hv_mps + rng.normal(0.0, noise_mps, len(R1))
    u2 = e.u_av_mps + rng.normal(0.0, noise_mps, len(R1))
    fit = fit_lambda(GAME, R1, R2, u1, u2, weights=(0.5, 0.5))
    assert fit.lam == pytest.approx(planted, abs=0.02)
    # the errors are the noise's: E|N(0, σ)| = σ·sqrt(2/π)
    assert fit.mae_hv_mps == pytest.approx(noise_mps * np.sqrt(2 / np.pi), rel=0.1)
    assert fit.mae_weighted_mps == pytest.approx(0.5 * (fit.mae_hv_mps + fit.mae_av_mps))


def test_lambda_fit_skips_pairs_without_both_classes() -> None:
    e = GAME.solve(R1, R2, 0.5)
    r1 = np.r_[R1, 0.0, 5.0]
    r2 = np.r_[R2, 5.0, 0.0]
    u1 = np.r_[e.u_hv_mps, np.nan, 99.0]
    u2 = np.r_[e.u_av_mps, 99.0, np.nan]
    fit = fit_lambda(GAME, r1, r2, u1, u2)
    assert fit.pairs == len(R1) and fit.lam == pytest.approx(0.5, abs=1e-4)
    with pytest.raises(ValueError):
        fit_lambda(GAME, [0.0], [3.0], [10.0], [10.0])


def test_lambda_loss_is_the_squared_weighted_error() -> None:
    e = GAME.solve(20.0, 10.0, 0.2)
    loss = lambda_loss(
        GAME, np.array([20.0]), np.array([10.0]), np.array([e.u_hv_mps + 1.0]),
        np.array([e.u_av_mps - 3.0]), np.array([0.2]), weights=(0.25, 0.75),
    )  # fmt: skip
    assert loss[0] == pytest.approx((0.25 * 1.0 + 0.75 * 3.0) ** 2, rel=1e-9)


def test_regression_on_a_planted_line() -> None:
    rng = np.random.default_rng(11)
    x = rng.uniform(-0.2, 0.6, 5000)
    exact = regress(x, 2.34 * x + 3.18)
    assert exact.slope == pytest.approx(2.34, abs=1e-12)
    assert exact.intercept == pytest.approx(3.18, abs=1e-12)
    assert exact.r == pytest.approx(1.0, abs=1e-12)
    noisy = regress(x, 2.34 * x + 3.18 + rng.normal(0.0, 0.4, len(x)))
    assert noisy.slope == pytest.approx(2.34, abs=0.05)
    assert noisy.intercept == pytest.approx(3.18, abs=0.02)
    # r of a line with noise: slope·sd(x) / sqrt(slope²·var(x) + σ²)
    sd = x.std()
    assert noisy.r == pytest.approx(2.34 * sd / np.sqrt((2.34 * sd) ** 2 + 0.16), abs=0.02)
    assert noisy.p_value < 1e-100 and noisy.n == len(x)
    assert regress(np.r_[x[:10], np.nan], np.r_[x[:10], 1.0]).n == 10


def test_max_flow_bins_and_raw() -> None:
    density = np.r_[np.full(10, 30.2), np.full(10, 40.4), np.full(3, 50.0)]
    flow = np.r_[np.full(10, 1500.0), np.linspace(1590.0, 1610.0, 10), np.full(3, 2500.0)]
    binned, raw = max_flow(density, flow, min_cells=10)
    assert binned == pytest.approx(1600.0) and raw == 2500.0
    assert max_flow([], [], 10) == (None, None)
    assert max_flow([1.0], [5.0], 10) == (None, 5.0)


def _cells(phase: str, e, jitter: float = 0.0) -> pl.DataFrame:
    n = len(e.rho_hv_vpm)
    return pl.DataFrame(
        {
            "run": ["r"] * n,
            "phase": [phase] * n,
            "scenario": ["d40_av50"] * n,
            "av_percent": [50] * n,
            "episode": [0] * n,
            "section": [0] * n,
            "t0_s": np.arange(n, dtype=float),
            "rho_hv_vpm": e.rho_hv_vpm + jitter,
            "rho_av_vpm": e.rho_av_vpm - jitter,
            "rho_vpm": e.rho_hv_vpm + e.rho_av_vpm,
            "u_hv_mps": e.u_hv_mps,
            "u_av_mps": e.u_av_mps,
            "u_mps": e.u_star_mps,
            "q_vph_lane": e.q_total_vph_lane,
        }
    )


def test_density_grid_rounds_half_up_and_averages() -> None:
    cells = pl.DataFrame(
        {
            "phase": ["eval"] * 4 + ["baseline"],
            "rho_hv_vpm": [9.5, 10.49, 10.2, 3.0, 10.0],
            "rho_av_vpm": [4.6, 5.4, 7.0, 0.4, 5.0],
            "u_hv_mps": [10.0, 12.0, 1.0, 5.0, 99.0],
            "u_av_mps": [20.0, 22.0, 1.0, None, 99.0],
            "u_mps": [15.0, 17.0, 1.0, 5.0, 99.0],
        }
    )
    g = density_grid(cells, "eval")
    assert g.rows(named=True)[1] == {
        "rho_hv": 10, "rho_av": 5, "n_cells": 2, "u_hv_mps": 11.0, "u_av_mps": 21.0, "u_mps": 16.0
    }  # fmt: skip
    assert g.filter(pl.col("rho_av") == 0)["u_av_mps"].to_list() == [None]
    assert len(g) == 3


def test_density_grid_means_do_not_depend_on_the_order_of_the_cells() -> None:
    """Speeds whose float sum depends on the order (1e16 + 1 - 1e16 is 0 or 1) give one mean in
    every order of the rows, across many rows so that polars splits them over its threads."""
    rng = np.random.default_rng(7)
    speeds = np.concatenate([[1e16, -1e16], rng.uniform(0.0, 30.0, 20_000)])
    cells = pl.DataFrame(
        {
            "phase": "eval",
            "rho_hv_vpm": 10.0,
            "rho_av_vpm": 5.0,
            "u_hv_mps": speeds,
            "u_av_mps": speeds,
            "u_mps": speeds,
        }
    )
    want = density_grid(cells, "eval")
    assert want["n_cells"].to_list() == [len(speeds)]
    for _ in range(5):
        shuffled = cells.sample(fraction=1.0, shuffle=True, seed=int(rng.integers(1 << 31)))
        assert density_grid(shuffled, "eval").equals(want)


def test_first_and_second_order_tables_on_a_simulation_that_is_the_model() -> None:
    """DRL data planted at the model's 2-pipe speeds, baseline data at its 1-pipe speed."""
    lam = 0.6
    r1, r2 = R1[R1 + R2 <= 60], R2[R1 + R2 <= 60]
    drl = density_grid(_cells("eval", GAME.solve(r1, r2, lam), jitter=0.2), "eval")
    one_pipe = GAME.solve(r1, r2, lam)
    base_cells = _cells("baseline", one_pipe).with_columns(
        u_hv_mps=pl.col("u_mps"), u_av_mps=pl.col("u_mps")
    )
    first = first_order(GAME, drl, density_grid(base_cells, "baseline"), lam)
    assert len(first) == len(r1)
    for sim, model in [
        ("sim_u_star_mps", "model_u_star_mps"),
        ("sim_u_hv_mps", "model_u_hv_mps"),
        ("sim_u_av_mps", "model_u_av_mps"),
        ("sim_q_hv_vph_lane", "model_q_hv_vph_lane"),
        ("sim_q_total_vph_lane", "model_q_total_vph_lane"),
        ("sim_q_one_pipe_vph_lane", "model_q_one_pipe_vph_lane"),
    ]:
        np.testing.assert_allclose(first[sim].to_numpy(), first[model].to_numpy(), atol=1e-9)
    second = second_order(first)
    for sim, model in [
        ("sim_du_hv_av_mps", "model_du_hv_av_mps"),
        ("sim_dq_hv_av_vph_lane", "model_dq_hv_av_vph_lane"),
        ("sim_speed_gain_hv_mps", "model_speed_gain_hv_mps"),
        ("sim_speed_gain_av_mps", "model_speed_gain_av_mps"),
        ("sim_flow_gain_vph_lane", "model_flow_gain_vph_lane"),
    ]:
        np.testing.assert_allclose(second[sim].to_numpy(), second[model].to_numpy(), atol=1e-6)
    assert (second["model_speed_gain_hv_mps"] >= -1e-9).all()
    assert (second["model_speed_gain_av_mps"] >= -1e-9).all()


def test_first_order_keeps_pairs_seen_in_only_one_phase() -> None:
    drl = density_grid(_cells("eval", GAME.solve(np.array([10.0]), np.array([10.0]))), "eval")
    base = density_grid(
        _cells("baseline", GAME.solve(np.array([5.0]), np.array([0.0]))), "baseline"
    )
    first = first_order(GAME, drl, base, 0.5).sort("rho_hv")
    assert first["rho_hv"].to_list() == [5, 10]
    assert first["sim_q_total_vph_lane"][0] is None and first["sim_u_star_mps"][1] is None
    assert first["model_u_av_mps"][0] is None  # no AVs at the pair: no AV speed


def test_fundamental_diagrams_model_curves_and_simulated_gain() -> None:
    rho = np.repeat(np.arange(10.0, 80.0), 12)
    base = GAME.solve(0.5 * rho, 0.5 * rho, 0.5)
    cells = pl.concat(
        [
            _cells("eval", base).with_columns(q_vph_lane=pl.col("q_vph_lane") + 50.0),
            _cells("baseline", base).with_columns(
                q_vph_lane=pl.lit(0.0) + base.q_one_pipe_vph_lane
            ),
        ]
    )
    fd = fundamental_diagrams(GAME, cells, 0.5, shares=(25, 50, 75), min_cells=10)
    gains = {r["av_percent"]: r for r in fd.gains.iter_rows(named=True)}
    assert set(gains) == {25, 50, 75}
    for share in (25, 50, 75):
        assert gains[share]["model_gain_vph_lane"] > 0
        curve = fd.curves.filter(pl.col("av_percent") == share)
        assert (curve["q_cr_vph_lane"] >= curve["q_one_pipe_vph_lane"] - 1e-6).all()
    # 50 % AV: eval flows are the model's CR flows + 50, baseline flows its 1-pipe flows
    expected = base.q_total_vph_lane.max() + 50.0 - base.q_one_pipe_vph_lane.max()
    assert gains[50]["sim_gain_vph_lane"] == pytest.approx(expected, rel=1e-9)
    assert gains[25]["sim_gain_vph_lane"] is None


def test_smallest_tau_per_class_over_scenarios() -> None:
    """The one computation of the smallest τ (queries.game.headline.pareto_verdict, what the
    summary and the report show): per scenario the smallest τ at which a class passes, then the
    largest over scenarios; any scenario not judged leaves every class's τ None."""
    rows = [  # scenario, tau, av_ok, hv_ok, pareto_efficient
        ("d25_av50", 0.00, False, True, False),
        ("d25_av50", 0.01, False, True, False),
        ("d25_av50", 0.02, True, True, True),
        ("d70_av75", 0.00, False, False, False),
        ("d70_av75", 0.01, True, True, True),
        ("d70_av75", 0.02, True, True, True),
        ("d40_av25", 0.00, None, None, None),
        ("d40_av25", 0.01, None, None, None),
        ("d40_av25", 0.02, None, None, None),
    ]
    frame = pl.DataFrame(
        [(*r, 2, 0 if r[2] is None else 2, 1.0, 1.0, None) for r in rows],
        schema=[
            "scenario",
            "tau",
            "av_ok",
            "hv_ok",
            "pareto_efficient",
            "n_eval_episodes",
            "n_episodes",
            "av_ratio",
            "hv_ratio",
            "short_of",
        ],
        orient="row",
    )
    judged = pareto_verdict(frame, ["d25_av50", "d70_av75"])
    assert judged["min_tau"] == {"HV": 0.01, "AV": 0.02, "both": 0.02}
    assert judged["verdict"] == "established at τ = 2 % in all 2 scenarios"
    per = {p["scenario"]: p["min_tau"] for p in judged["scenarios"]}
    assert per == {
        "d25_av50": {"HV": 0.0, "AV": 0.02, "both": 0.02},
        "d70_av75": {"HV": 0.01, "AV": 0.01, "both": 0.01},
    }
    every = pareto_verdict(frame, ["d25_av50", "d70_av75", "d40_av25"])
    assert every["min_tau"] == {"HV": None, "AV": None, "both": None}
    assert (every["n_judged"], every["n_scenarios"], every["established"]) == (2, 3, False)


def test_game_cli_no_avs_gives_the_hv_nominal_speed() -> None:
    out = json.loads(run_cli("queries", "game", "--rho-hv", "40", "--rho-av", "0", "--json").stdout)
    assert out["u_hv_mps"] == pytest.approx(float(GAME.hv.exact_speed_mps(40.0)), abs=1e-3)
    assert out["surplus"] == pytest.approx(0.0, abs=1e-9) and out["u_av_mps"] is None
    table = run_cli("queries", "game", "--rho-hv", "20", "--rho-av", "20", "--lam", "0.5").stdout
    assert "u* (1-pipe speed)" in table and "2-pipe (CR)" in table
    bad = run_cli("queries", "game", "--rho-hv", "20", "--rho-av", "20", "--lam", "2", check=False)
    assert bad.returncode == 2 and "--lam" in bad.stderr


def test_cells_from_a_real_smoke_lake(smoke_lake) -> None:
    from lake.catalog import connect

    with connect(smoke_lake) as con:
        cells = load_cells(con, "smoke")
        n = con.sql(
            "select count(*) from edie_cells() where phase in ('eval', 'baseline') "
            "and cls = 'ALL' and t0_s >= 100"
        ).fetchall()[0][0]
    assert len(cells) == n > 0
    assert set(cells["phase"]) == {"eval", "baseline"}
    np.testing.assert_allclose(
        (cells["rho_hv_vpm"] + cells["rho_av_vpm"]).to_numpy(),
        cells["rho_vpm"].to_numpy(),
        rtol=1e-9,
    )
    flow = (cells["rho_vpm"] * cells["u_mps"]).to_numpy() * VPM_MPS_TO_VPH
    np.testing.assert_allclose(flow, cells["q_vph_lane"].to_numpy(), rtol=1e-6)


def test_summary_cli_on_the_smoke_lake(smoke_lake) -> None:
    lake = ("--lake", str(smoke_lake), "--run", "smoke")
    default = json.loads(run_cli("queries", "summary", *lake, "--json").stdout)
    assert default["window"] == "equilibrium"  # the paper's sampling
    assert default["pareto"]["n_scenarios"] == len(default["pareto"]["scenarios"]) > 0
    assert default["pareto"]["established"] == (default["pareto_min_tau"]["both"] is not None)
    out = run_cli("queries", "summary", *lake, "--window", "loaded", "--json")
    s = json.loads(out.stdout)
    assert 0.0 <= s["lambda"]["lam"] <= 1.0 and s["lambda"]["pairs"] > 0
    assert set(s["max_flow_gain_vph_lane"]) == {"50", "75"}  # the smoke's AV shares
    assert s["max_flow_gain_vph_lane"]["75"]["model"] > 0
    assert {"slope", "intercept", "p_value", "r", "n"} <= set(s["surplus_vs_gain"])
    assert set(s["pareto_min_tau"]) >= {"HV", "AV", "both"}
    # the smoke profile runs no single-class rings: the segregation bound is not measured
    bounds = s["segregation_bound_vph_lane"]
    assert set(bounds) == {"50", "75"}
    assert all(b["bound"] is None and b["not_measured"] == NO_RINGS for b in bounds.values())
    table = run_cli("queries", "summary", *lake, "--window", "loaded").stdout
    assert "lambda*" in table and "max-flow gain 75% AV" in table
    assert re.search(r"\(model of the lanes: interpolated\) +" + re.escape(NO_RINGS), table)
    missing = run_cli("queries", "summary", "--lake", str(smoke_lake), "--run", "x", check=False)
    assert missing.returncode == 2 and "not in the lake" in missing.stderr


def test_idm_points_and_check_on_planted_single_class_cells() -> None:
    rho = np.linspace(10.0, 100.0, 20)
    hv = GAME.hv.speed_mps(rho) - 0.5
    av = GAME.av.speed_mps(rho) + 0.25
    cells = pl.DataFrame(
        {
            "phase": ["baseline"] * 40 + ["eval"],
            "scenario": ["d40_av0"] * 20 + ["d40_av100"] * 20 + ["d40_av0"],
            "av_percent": [0] * 20 + [100] * 20 + [0],
            "episode": [0] * 41,
            "rho_vpm": np.r_[rho, rho, 50.0],
            "u_mps": np.r_[hv, av, 99.0],
        }
    )
    points = idm_points(GAME, cells)
    assert len(points) == 40
    check = {r["cls"]: r for r in idm_check(points).iter_rows(named=True)}
    assert check["HV"]["mean_error_mps"] == pytest.approx(-0.5, abs=1e-9)
    assert check["AV"]["mae_mps"] == pytest.approx(0.25, abs=1e-9) and check["AV"]["cells"] == 20
    curves = nominal_curves(GAME)
    assert curves.filter(pl.col("cls") == "HV")["u_mps"][0] == pytest.approx(21.25)
    assert curves.filter(pl.col("cls") == "AV")["u_mps"][-1] == 0.0


def test_surplus_points_join_cells_to_gains_at_rounded_densities() -> None:
    e = GAME.solve(np.array([20.4, 30.6, 0.2]), np.array([10.5, 20.0, 30.0]))
    cells = _cells("eval", e)  # t0_s = 0, 1, 2
    gains = pl.DataFrame(
        {
            "run": "r",
            "scenario": "d40_av50",
            "episode": 0,
            "t0_s": [0.0, 1.0, 2.0],
            "gain": [0.1, 0.2, 0.3],
        }
    )
    points = surplus_points(GAME, cells, gains)
    assert points["rho_hv"].to_list() == [20, 31]  # the third cell has no HVs once rounded
    assert points["gain"].to_list() == [0.1, 0.2]
    expected = 100 * GAME.solve(np.array([20.0, 31.0]), np.array([11.0, 20.0])).surplus
    np.testing.assert_allclose(points["surplus_pct"].to_numpy(), expected)
    steps = pl.DataFrame(
        {"rho_hv_vpm": [10.0, 10.0], "rho_av_vpm": [30.0, 30.0], "gain": [0.0, 1.0]}
    )
    by_step = surplus_points_by_step(GAME, steps)
    assert by_step["surplus_pct"][0] == pytest.approx(100 * float(GAME.solve(10.0, 30.0).surplus))
