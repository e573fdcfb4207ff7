"""The honest headline rules of `queries summary` on hand-built lakes whose verdicts are known by
construction: a scenario that never settles leaves the Pareto verdict "not established", λ* on a
bound is flagged, and a DQN below `keep` is a failed training (a `policy_check`-shaped relation
written into the catalog by hand, as the comparators' branch will provide it)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import duckdb
import numpy as np
import polars as pl
import pytest
from conftest import run_cli
from test_queries_handbuilt import RUN, HandLake, _settled_episode

from lake.catalog import build_catalog, connect
from queries.game.fit import fit_lambda
from queries.game.headline import (
    NOT_CHECKED,
    benchmark,
    episode_regression,
    headline,
    lambda_flags,
    pareto_verdict,
    policy_verdict,
)
from queries.game.model import default_game
from queries.install import install
from queries.relations import fetch
from queries.summary import figures

GAME = default_game()
SETTLES, NEVER = "d40_av50", "d70_av50"


def _lake(root: Path) -> HandLake:
    """d40_av50: eval and its twin settle (AVs 2.5 % slower under DRL); d70_av50: the eval
    episode never settles (its vehicles bunched), its baseline twin does."""
    hand = HandLake(root)
    hand.episode("eval", SETTLES, 0, _settled_episode(9.75, 10.0), seed=1)
    hand.episode("baseline", SETTLES, 0, _settled_episode(10.0, 10.0), seed=1)
    hand.episode("eval", NEVER, 0, _settled_episode(10.0, 10.0, spread=False), seed=2)
    hand.episode("baseline", NEVER, 0, _settled_episode(10.0, 10.0), seed=2)
    return hand


def _with_policy_check(root: Path, rows: str) -> None:
    """The catalog with a `policy_check` of the agreed shape: per run and scenario, the mean AV
    reward per episode under eval, keep and random, and the two verdicts."""

    def extra(con: duckdb.DuckDBPyConnection) -> None:
        install(con)
        con.execute(
            "create or replace macro policy_check() as table select * from (values "
            + rows
            + ") as t (run, scenario, eval_reward, keep_reward, random_reward, "
            "dqn_beats_keep, dqn_beats_random)"
        )

    build_catalog(root, install=extra)


def _summary(root: Path, *args: str) -> str:
    return run_cli("queries", "summary", "--lake", str(root), "--run", RUN, *args).stdout


def test_a_scenario_that_never_settles_leaves_the_verdict_not_established(tmp_path: Path) -> None:
    hand = _lake(tmp_path / "lake")
    with hand.connect() as con:
        rows = pl.from_arrow(fetch(con, "pareto", run=RUN))
    s = json.loads(_summary(hand.root, "--json"))
    p = s["pareto"]
    assert p["verdict"].startswith("not established: 1 of 2 scenarios not judged")
    assert NEVER in p["verdict"] and not p["established"]
    assert (p["n_judged"], p["n_scenarios"]) == (1, 2)
    assert s["pareto_min_tau"] == {
        "n_scenarios": 2,
        "n_judged": 1,
        "HV": None,
        "AV": None,
        "both": None,
    }
    never = next(x for x in p["scenarios"] if x["scenario"] == NEVER)
    assert never["why_not_judged"] == "none of its 1 eval episodes reached equilibrium"
    # the judged scenario alone: pareto's default 600 s window runs from 100 s to the episode's
    # end (130 s): AVs at 20 × 9.75 + 11 × 1 against 20 × 10 + 11 × 1 m/s need τ = 3 %
    settles = next(x for x in p["scenarios"] if x["scenario"] == SETTLES)
    assert settles["av_ratio"] == pytest.approx(206 / 211, rel=1e-6)
    assert settles["min_tau"] == {"HV": 0.0, "AV": 0.03, "both": 0.03}
    alone = pareto_verdict(rows, [SETTLES])
    assert alone["established"] and alone["verdict"] == "established at τ = 3 % in all 1 scenarios"
    assert alone["min_tau"] == {"HV": 0.0, "AV": 0.03, "both": 0.03}
    text = _summary(hand.root)
    assert f"Pareto verdict: not established: 1 of 2 scenarios not judged ({NEVER}" in text
    # no keep or random episodes in the lake: never a success
    assert s["policy_check"]["status"] == "not checked"
    assert text.splitlines()[0] == f"policy check: {NOT_CHECKED} in {SETTLES}, {NEVER}"
    assert "FAILED" not in text


def test_a_dqn_below_keep_is_a_failed_training(tmp_path: Path) -> None:
    hand = _lake(tmp_path / "lake")
    _with_policy_check(
        hand.root,
        f"('{RUN}', '{SETTLES}', -5.0e0, -2.0e0, -9.0e0, false, true), "
        f"('{RUN}', '{NEVER}', 3.0e0, 1.0e0, 0.0e0, true, true)",
    )
    text = _summary(hand.root)
    first = text.splitlines()[0]
    assert first.startswith("FAILED:") and SETTLES in first and NEVER not in first
    row = next(line for line in text.splitlines() if line.startswith(SETTLES))
    assert "FAILED" in row  # the per-scenario table
    s = json.loads(_summary(hand.root, "--json"))
    assert s["policy_check"]["status"] == "failed"
    got = {x["scenario"]: x for x in s["policy_check"]["scenarios"]}
    assert got[SETTLES]["values"]["keep_reward"] == -2.0
    assert _summary(hand.root, "--markdown").startswith("**FAILED:")


def test_the_policy_check_is_passed_only_where_every_scenario_was_checked() -> None:
    rows = pl.DataFrame(
        {
            "run": [RUN, RUN],
            "scenario": [SETTLES, NEVER],
            "dqn_beats_keep": [True, None],
            "dqn_beats_random": [True, None],
        }
    )
    partly = policy_verdict(rows, [SETTLES, NEVER])
    assert partly["status"] == "not checked"
    assert partly["line"] == f"{NOT_CHECKED} in {NEVER}"
    missing = policy_verdict(rows.head(1), [SETTLES, NEVER])  # no row at all for d70
    assert missing["status"] == "not checked" and NEVER in missing["line"]
    done = policy_verdict(rows.with_columns(pl.lit(True).alias("dqn_beats_keep")), [SETTLES, NEVER])
    assert done["status"] == "passed"
    below_random = rows.with_columns(
        pl.lit(True).alias("dqn_beats_keep"), pl.Series("dqn_beats_random", [True, False])
    )
    lost = policy_verdict(below_random, [SETTLES, NEVER])  # it must beat random too
    assert lost["status"] == "failed"
    assert lost["line"] == (
        "FAILED: training: the DQN's AVs earn no more reward than under random lane changes "
        f"in {NEVER}"
    )
    assert policy_verdict(None, [SETTLES])["status"] == "not checked"


def test_where_no_lane_change_was_possible_the_dqn_is_neither_passed_nor_failed() -> None:
    """Where no change was ever possible the DQN's vehicles move as keep's: equal rewards,
    which is not a failed training, nor a learned one."""
    rows = pl.DataFrame(
        {
            "run": [RUN, RUN],
            "scenario": [SETTLES, NEVER],
            "dqn_beats_keep": [True, False],
            "dqn_beats_random": [True, False],
            "same_as_keep": [False, True],
            "random_same_as_keep": [False, True],
        }
    )
    v = policy_verdict(rows, [SETTLES, NEVER])
    assert v["status"] == "passed"
    assert [p["status"] for p in v["scenarios"]] == ["passed", "same as keep"]
    assert v["line"] == (
        f"the DQN's AVs earn more reward than under keep and under random in {SETTLES}; in "
        f"{NEVER} no lane change was possible (the DQN's and random's vehicles move as keep's: "
        "no requested change was carried out): nothing learned to judge there"
    )
    # a DQN that never changes lane where random does and earns more: judged, and a tie with
    # keep fails
    kept = rows.with_columns(pl.Series("random_same_as_keep", [False, False]))
    assert [p["status"] for p in policy_verdict(kept, [SETTLES, NEVER])["scenarios"]] == [
        "passed",
        "failed",
    ]
    # ... unless random's changes earn less than keeping the lane: the DQN learned to keep it
    learned = kept.with_columns(pl.Series("dqn_beats_random", [True, True]))
    v = policy_verdict(learned, [SETTLES, NEVER])
    assert v["status"] == "passed"
    assert [p["status"] for p in v["scenarios"]] == ["passed", "learned keep"]
    assert v["line"] == (
        f"the DQN's AVs earn more reward than under keep and under random in {SETTLES}; in "
        f"{NEVER} it learned never to change lane (its vehicles move as keep's, and earn more "
        "than random's)"
    )
    assert policy_verdict(learned.filter(pl.col("scenario") == NEVER), [NEVER])["status"] == (
        "not checked"
    )
    only_same = policy_verdict(rows.filter(pl.col("scenario") == NEVER), [NEVER])
    assert only_same["status"] == "not checked"


R1, R2 = (a.ravel() for a in np.meshgrid(np.arange(1.0, 41.0), np.arange(1.0, 41.0)))


def test_lambda_on_a_bound_is_flagged_and_an_interior_one_is_not(tmp_path: Path) -> None:
    at_one = GAME.solve(R1, R2, 1.0)
    fit = fit_lambda(GAME, R1, R2, at_one.u_hv_mps + 0.5, at_one.u_av_mps)
    assert fit.lam == pytest.approx(1.0, abs=1e-3)
    flags = lambda_flags(fit)
    assert flags["on_bound"] and flags["bound"] == 1.0 and not flags["flat"]
    assert flags["note"] == "on the bound: the fit did not find an interior minimum"
    inside = GAME.solve(R1, R2, 0.37)
    assert not lambda_flags(fit_lambda(GAME, R1, R2, inside.u_hv_mps, inside.u_av_mps))["on_bound"]
    # pairs beyond the 2-pipe regime have no surplus: the loss cannot pick a λ
    hv, av = np.array([199.0, 198.0]), np.array([16.0, 17.0])
    e = GAME.solve(hv, av, 0.5)
    assert np.all(e.surplus <= 0)
    flat = lambda_flags(fit_lambda(GAME, hv, av, e.u_hv_mps, e.u_av_mps))
    assert flat["flat"] and "does not depend on λ" in flat["note"]
    # the summary's λ row carries the flag, the loss row its unit
    hand = _lake(tmp_path / "lake")
    with hand.connect() as con:
        b = benchmark(con, RUN)
    rows = {
        f.label: dataclasses.astuple(f) for f in figures(headline(dataclasses.replace(b, fit=fit)))
    }
    assert rows["lambda* (HVs' share of the surplus), game model fit"][1] == (
        "1.0000 (on the bound: the fit did not find an interior minimum)"
    )
    assert rows["lambda fit: loss L(lambda*)"][3] == "(m/s)^2"
    assert rows["MAE HV speed, game model at lambda* vs simulation"][2:4] == (
        "3.50",
        f"mph (ours: {fit.mae_hv_mps:.2f} m/s)",
    )
    # a λ on the bound never agrees with the paper's
    assert rows["lambda* (HVs' share of the surplus), game model fit"][4] == "NO"


def test_the_episode_level_regression_has_one_point_per_episode() -> None:
    # three episodes on surplus = 2·gain + 1, their cells scattered around the episode's mean
    points = pl.DataFrame(
        {
            "scenario": ["a"] * 6,
            "episode": [0, 0, 1, 1, 2, 2],
            "gain": [0.0, 2.0, 2.0, 4.0, 4.0, 6.0],
            "surplus_pct": [0.0, 6.0, 8.0, 6.0, 12.0, 10.0],
        }
    )
    r = episode_regression(points)
    assert r is not None and r.n == 3
    assert (r.slope, r.intercept) == (pytest.approx(2.0), pytest.approx(1.0))
    assert episode_regression(points.head(4)) is None  # two episodes: no regression


def test_the_episode_level_regression_does_not_depend_on_the_order_of_the_cells() -> None:
    """The same cells in any row order give the same digits (many cells per episode, so that
    polars splits an episode's rows over its threads)."""
    rng = np.random.default_rng(3)
    n = 60_000
    points = pl.DataFrame(
        {
            "scenario": rng.choice(["a", "b"], n),
            "episode": rng.integers(0, 5, n),
            "gain": rng.normal(0.0, 1.0, n) * 10.0 ** rng.integers(-8, 8, n),
            "surplus_pct": rng.normal(3.0, 1.0, n) * 10.0 ** rng.integers(-8, 8, n),
        }
    )
    want = episode_regression(points)
    assert want is not None and want.n == 10
    for seed in range(4):
        assert episode_regression(points.sample(fraction=1.0, shuffle=True, seed=seed)) == want


def test_the_report_says_a_failed_training_in_red(tmp_path: Path) -> None:
    from viz.report import FAILED_STYLE, headline_html
    from viz.report.context import Context

    hand = _lake(tmp_path / "lake")
    _with_policy_check(hand.root, f"('{RUN}', '{SETTLES}', -5.0e0, -2.0e0, -9.0e0, false, true)")
    with connect(hand.root) as con:
        policy, page = headline_html(Context(con, RUN))
    banner = f"<section id='policy-check'><p class='policy-line' style='{FAILED_STYLE}'>FAILED:"
    assert policy.startswith(banner) and SETTLES in policy.split("</p>")[0]
    assert "not established: 1 of 2 scenarios not judged" in page
    build_catalog(hand.root, install=install)  # no policy_check: not checked, never in red
    with connect(hand.root) as con:
        policy, page = headline_html(Context(con, RUN))
    assert FAILED_STYLE not in policy + page and NOT_CHECKED in policy
