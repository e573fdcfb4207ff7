"""Every comparison of the paper's game section on one run (`benchmark`), and its headline
figures beside the paper's (`headline`, what `python -m queries summary` prints).

The headline is honest by rule: a Pareto verdict covers every mixed-traffic scenario of the run
(one whose evaluation never reaches equilibrium is "not judged", and the verdict is then "not
established", never a τ); λ* within one grid step of a bound of [0, 1] is flagged; every model
figure is labelled as the game model's; a regression's p-value over Edie cells carries its
caveat beside an episode-level regression; a trained DQN whose AVs earn no more reward than
under `keep` in any scenario is a failed training (`policy_check`), and where that cannot be checked
the headline says "not checked", never a success.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import duckdb
import polars as pl

from queries import paper
from queries.game.compare import (
    SEGREGATION_IS,
    SURPLUS_LEVELS,
    FundamentalDiagrams,
    Regression,
    SegregationBound,
    first_order,
    fundamental_diagrams,
    idm_check,
    idm_points,
    regress,
    second_order,
    segregation_bounds,
    surplus_points,
    surplus_points_by_step,
)
from queries.game.data import (
    load_cell_gains,
    load_cells,
    load_single_class_fd,
    load_step_gains,
    run_game,
    run_lanes,
)
from queries.game.fit import (
    DEFAULT_WEIGHTS,
    LambdaFit,
    density_grid,
    exact_mean,
    fit_lambda_on_grid,
    round_half_up,
)
from queries.game.model import Game, V0Treatment
from queries.relations import catalog_relations, fetch
from queries.significance import lane_change_significance

POLICY_RELATION = "policy_check"  # per run and scenario: mean AV reward per episode by policy
# per run, scenario and group (AVs the DQN made change lane, the others): the DQN's gain on keep
GAIN_SPLIT_RELATION = "policy_gain_split"
# per-scenario words of `policy_verdict`'s status, for the summary and the report
POLICY_WORDS = {
    "failed": "FAILED",
    "passed": "beats keep and random",
    "same as keep": "no lane change possible: the DQN's and random's vehicles move as keep's "
    "(no requested change carried out), so there is nothing learned to judge",
    "learned keep": "learned never to change lane: its vehicles move as keep's, and earn more "
    "than random's",
    "not checked": "not checked: no keep/random episodes",
}
CONVERGENCE_RELATION = "convergence"  # per run and scenario: when the training curve flattened
NOT_CHECKED = "not checked: no keep/random episodes"
WINDOW_TEXT = {
    "equilibrium": "Edie cells inside each episode's equilibrium window (the 600 s after it first "
    "reaches equilibrium, as the paper samples); --window loaded: every cell after loading",
    "loaded": "every Edie cell after the loading period (not the paper's sampling: it uses the "
    "600 s after equilibrium, --window equilibrium)",
}
LOSS_UNIT = "(m/s)^2"
CELL_CAVEAT = (
    "the p-value treats every point as independent; neighbouring Edie cells (or steps) of one "
    "episode are not, so it overstates the significance: test on the episode-level regression"
)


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
    # per mixed AV share: perfect segregation (from the run's single-class rings) − no control
    segregation: SegregationBound
    surplus: pl.DataFrame
    regression: Regression | None
    pareto_rows: pl.DataFrame  # the run's `pareto` rows: per scenario and τ
    scenarios: list[str]  # the run's mixed-traffic scenarios (0 < AV share < 100 %)
    episodes: pl.DataFrame  # per phase and scenario: committed episodes (`n`)
    policy: pl.DataFrame | None  # the run's `policy_check` rows; None: no such relation
    gain_split: pl.DataFrame | None  # the run's `policy_gain_split` rows against keep
    lane_changes: list[dict[str, Any]]  # DRL vs no control per scenario and class (+ "ALL")
    convergence: pl.DataFrame | None  # the run's `convergence` rows; None: no such relation
    idm_points: pl.DataFrame
    window: str
    surplus_level: str

    @property
    def idm(self) -> pl.DataFrame:
        return idm_check(self.idm_points)

    @property
    def pareto(self) -> dict[str, Any]:
        return pareto_verdict(self.pareto_rows, self.scenarios)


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
    step at the ring's class densities (`"step"`). `window`: every cell after loading
    (`"loaded"`, this function's default, which the report still reads) or the cells of each
    episode's equilibrium window (`"equilibrium"`, as the paper; `queries summary`'s default).
    The headline states which (`window_is`).
    """
    game = run_game(con, run, v0)
    cells = load_cells(con, run, window=window)
    idm_cells = cells if idm_run in (None, run) else load_cells(con, idm_run)
    drl, base = density_grid(cells, "eval"), density_grid(cells, "baseline")
    try:
        fit = fit_lambda_on_grid(game, drl, weights=weights)
    except ValueError:
        fit = None
    lam = fit.lam if fit is not None else paper.LAMBDA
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
    scenarios = _mixed_scenarios(con, run)
    shares = [a for s in scenarios if (a := av_percent(s)) is not None]
    return Benchmark(
        run=run,
        game=game,
        cells=cells,
        fit=fit,
        first_order=first,
        second_order=second_order(first),
        fundamental=fundamental_diagrams(game, cells, lam, min_cells=min_cells),
        segregation=segregation_bounds(
            load_single_class_fd(con, run), cells, shares, run_lanes(con, run), min_cells
        ),
        surplus=surplus,
        regression=regression,
        pareto_rows=pl.from_arrow(fetch(con, "pareto", run=run)),
        scenarios=scenarios,
        episodes=_episode_counts(con, run),
        policy=_policy_rows(con, run),
        gain_split=_relation_rows(con, GAIN_SPLIT_RELATION, run),
        lane_changes=[r for r in lane_change_significance(con) if r["run"] == run],
        convergence=_relation_rows(con, CONVERGENCE_RELATION, run),
        idm_points=idm_points(game, idm_cells),
        window=window,
        surplus_level=surplus_level,
    )


def av_percent(scenario: str) -> int | None:
    """The AV share [%] of a scenario name such as `d40_av75`; None for another name."""
    m = re.search(r"_av([0-9]+)$", scenario)
    return int(m[1]) if m else None


def _mixed_scenarios(con: duckdb.DuckDBPyConnection, run: str) -> list[str]:
    """The run's scenarios with both classes: those of its profile and those it has episodes of."""
    rows = fetch(con, "runs", run=run).to_pylist()
    profile = rows[0]["profile"] if rows else None
    profile = json.loads(profile) if isinstance(profile, str) else (profile or {})
    names = set(profile.get("scenarios") or []) | set(
        fetch(con, "episodes", run=run).column("scenario").to_pylist()
    )
    return sorted(s for s in names if (a := av_percent(s)) is None or 0 < a < 100)


def _episode_counts(con: duckdb.DuckDBPyConnection, run: str) -> pl.DataFrame:
    episodes = pl.from_arrow(fetch(con, "episodes", run=run))
    return episodes.group_by("phase", "scenario").agg(n=pl.len()).sort("phase", "scenario")


def _policy_rows(con: duckdb.DuckDBPyConnection, run: str) -> pl.DataFrame | None:
    """The run's rows of `policy_check` (per scenario: the mean AV reward per episode under eval,
    keep and random, and the booleans `dqn_beats_keep`, `dqn_beats_random`; null where a policy
    has no episodes), or None where the catalog has no such relation."""
    return _relation_rows(con, POLICY_RELATION, run)


def _relation_rows(con: duckdb.DuckDBPyConnection, name: str, run: str) -> pl.DataFrame | None:
    """The run's rows of relation `name`, or None where the catalog has no such relation."""
    if name not in catalog_relations(con):
        return None
    return pl.from_arrow(fetch(con, name, run=run))


def pareto_verdict(rows: pl.DataFrame, scenarios: Sequence[str]) -> dict[str, Any]:
    """The Pareto verdict over every scenario of `scenarios`, from `pareto` rows (per scenario
    and τ). A scenario is judged when its verdicts are not null (some eval episode reached
    equilibrium). The verdict is "established" at the smallest τ at which every scenario is
    Pareto-efficient, and "not established" when any scenario is not judged (whatever the others
    say) or no τ of the relation suffices; the τ per class is then None."""
    taus = sorted(rows["tau"].unique().to_list()) if not rows.is_empty() else []
    per = []
    for scenario in scenarios:
        r = rows.filter(pl.col("scenario") == scenario).sort("tau")
        n_eval = int(r["n_eval_episodes"][0]) if not r.is_empty() else 0
        n_judged = int(r["n_episodes"][0] or 0) if not r.is_empty() else 0
        judged = not r.is_empty() and r["pareto_efficient"].is_not_null().all()
        if judged:
            why = None
        elif n_eval == 0:
            why = "no eval episode with a baseline twin"
        else:
            why = f"none of its {n_eval} eval episodes reached equilibrium"
        min_tau = {}
        for key, column in (("HV", "hv_ok"), ("AV", "av_ok"), ("both", "pareto_efficient")):
            ok = r.filter(pl.col(column).fill_null(False))["tau"] if judged else pl.Series([])
            min_tau[key] = float(ok.min()) if len(ok) else None
        first = r.row(0, named=True) if not r.is_empty() else {}
        per.append(
            {
                "scenario": scenario,
                "judged": judged,
                "eval_episodes": n_eval,
                "judged_episodes": n_judged,
                "av_ratio": first.get("av_ratio"),
                "hv_ratio": first.get("hv_ratio"),
                "short_of_at_tau_0": first.get("short_of") if judged else None,
                "min_tau": min_tau,
                "why_not_judged": why,
            }
        )
    not_judged = [p for p in per if not p["judged"]]
    min_tau: dict[str, float | None] = {"HV": None, "AV": None, "both": None}
    if not per:
        verdict = "not established: the run has no mixed-traffic scenario"
    elif not_judged:
        verdict = (
            f"not established: {len(not_judged)} of {len(per)} scenarios not judged ("
            + "; ".join(f"{p['scenario']}: {p['why_not_judged']}" for p in not_judged)
            + ")"
        )
    else:
        for key in min_tau:
            values = [p["min_tau"][key] for p in per]
            min_tau[key] = None if None in values else max(values)
        if min_tau["both"] is None:
            verdict = (
                f"not established: no τ up to {100 * max(taus):.0f} % makes both classes "
                f"Pareto-efficient in all {len(per)} scenarios"
            )
        else:
            verdict = (
                f"established at τ = {100 * min_tau['both']:.0f} % in all {len(per)} scenarios"
            )
    return {
        "verdict": verdict,
        "established": bool(per) and not not_judged and min_tau["both"] is not None,
        "n_scenarios": len(per),
        "n_judged": len(per) - len(not_judged),
        "taus": taus,
        "min_tau": min_tau,
        "scenarios": per,
    }


def lambda_flags(fit: LambdaFit) -> dict[str, Any]:
    """Whether λ* lies within one grid step of a bound of [0, 1] (then the fit found no interior
    minimum), or the loss does not depend on λ at all (no fitted pair has a surplus)."""
    step = float(fit.curve_lam[1] - fit.curve_lam[0])
    spread = float(fit.curve_loss.max() - fit.curve_loss.min())
    flat = spread <= 1e-12 * max(1.0, float(fit.curve_loss.max()))
    bound = 0.0 if fit.lam < step else 1.0 if fit.lam > 1.0 - step else None
    if flat:
        note = "the loss does not depend on λ: no fitted density pair has a cooperation surplus"
    elif bound is not None:
        note = "on the bound: the fit did not find an interior minimum"
    else:
        note = None
    return {"on_bound": bound is not None, "bound": bound, "flat": flat, "note": note}


def episode_regression(surplus: pl.DataFrame) -> Regression | None:
    """The surplus regression on one point per eval episode: its mean gain, its mean surplus [%]
    (episodes are independent runs; their cells and steps are not)."""
    if surplus.is_empty():
        return None
    per = (  # the episode means whatever order the cells come in, the episodes in key order
        surplus.group_by("scenario", "episode")
        .agg(gain=exact_mean("gain"), surplus_pct=exact_mean("surplus_pct"))
        .sort("scenario", "episode")
    )
    try:
        return regress(per["gain"].to_numpy(), per["surplus_pct"].to_numpy())
    except ValueError:
        return None


def gain_split(rows: pl.DataFrame | None) -> dict[str, dict[str, Any]]:
    """Per scenario, the DQN's gain on keep split between the AVs it made change lane
    ("movers") and the others ("stayers"): AVs per episode, mean speed difference against the
    same vehicle under keep [m/s], reward difference per episode (the two add up to the policy
    check's DQN - keep)."""
    out: dict[str, dict[str, Any]] = {}
    for r in [] if rows is None else rows.sort("scenario", "moved").to_dicts():
        if r["reward_diff_per_episode"] is None:
            continue  # no keep twins to pair with
        group = "movers" if r["moved"] else "stayers"
        out.setdefault(r["scenario"], {})[group] = {
            "avs_per_episode": r["avs_per_episode"],
            "speed_diff_mps": r["speed_diff_mps"],
            "reward_diff_per_episode": r["reward_diff_per_episode"],
        }
    return out


def policy_verdict(rows: pl.DataFrame | None, scenarios: Sequence[str]) -> dict[str, Any]:
    """The trained DQN against the comparators in every scenario of `scenarios`. It must earn
    its AVs more reward than both `keep` and `random` (mean AV reward per episode): "failed"
    when it does not in any scenario, "passed" only when every scenario was checked and none
    failed, else "not checked" (never an unmeasured success). A scenario whose eval episodes
    move as keep's (`same_as_keep`: the DQN's AVs never changed lane), neither
    passes nor fails when random's are keep's too (no lane change was ever possible): nothing
    was learned there to judge, and the line says so. Where random's are not keep's and earn
    less, the DQN has learned never to change lane, the better of the two trivial policies
    there ("learned keep"): not a loss to keep, and the line names those scenarios apart from
    the ones it beats."""
    per = []
    names = list(scenarios) + sorted(
        set(rows["scenario"].to_list() if rows is not None else []) - set(scenarios)
    )
    for scenario in names:
        r = rows.filter(pl.col("scenario") == scenario) if rows is not None else None
        row = r.row(0, named=True) if r is not None and not r.is_empty() else {}
        beats_keep, beats_random = row.get("dqn_beats_keep"), row.get("dqn_beats_random")
        # no lane change was possible: the DQN's and random's episodes are keep's
        same = bool(row.get("same_as_keep")) and bool(row.get("random_same_as_keep"))
        if beats_keep is None:
            status = "not checked"
        elif same:
            status = "same as keep"
        elif row.get("same_as_keep") and beats_random:
            status = "learned keep"
        elif beats_keep and beats_random is not False:
            status = "passed"
        else:
            status = "failed"
        values = {k: v for k, v in row.items() if k not in ("run", "scenario", "phase")}
        per.append(
            {
                "scenario": scenario,
                "status": status,
                "checked": beats_keep is not None,
                "dqn_beats_keep": beats_keep,
                "dqn_beats_random": beats_random,
                "dqn_beats_seek": row.get("dqn_beats_seek"),
                "same_as_keep": same,
                "values": values,
            }
        )

    def having(status: str) -> list[str]:
        return [p["scenario"] for p in per if p["status"] == status]

    failed, unchecked, same = having("failed"), having("not checked"), having("same as keep")
    passed, kept = having("passed"), having("learned keep")
    below_keep = [p["scenario"] for p in per if p["status"] == "failed" and not p["dqn_beats_keep"]]
    below_random = [
        p["scenario"] for p in per if p["status"] == "failed" and p["dqn_beats_random"] is False
    ]
    notes = (  # the scenarios neither passed nor failed, named apart
        f"; in {', '.join(same)} no lane change was possible (the DQN's and random's vehicles "
        "move as keep's: no requested change was carried out): nothing learned to judge there"
        if same
        else ""
    ) + (
        f"; in {', '.join(kept)} it learned never to change lane (its vehicles move as keep's, "
        "and earn more than random's)"
        if kept
        else ""
    )
    if failed:
        status = "failed"
        parts = []
        if below_keep:
            parts.append(f"than under keep (never change lane) in {', '.join(below_keep)}")
        if below_random:
            parts.append(f"than under random lane changes in {', '.join(below_random)}")
        line = (
            "FAILED: training: the DQN's AVs earn no more reward "
            + "; and no more ".join(parts)
            + notes
        )
    elif rows is None:
        status, line = "not checked", f"{NOT_CHECKED} (the catalog has no {POLICY_RELATION})"
    elif not per:
        status, line = "not checked", "not checked: the run has no scenario to check"
    elif unchecked:
        status, line = "not checked", f"{NOT_CHECKED} in {', '.join(unchecked)}"
    elif not passed:
        status = "not checked"
        line = "not checked: the DQN's AVs never changed lane in any scenario" + notes
    else:
        status = "passed"
        line = (
            "the DQN's AVs earn more reward than under keep and under random in "
            + (f"all {len(per)} scenarios" if len(passed) == len(per) else ", ".join(passed))
            + notes
        )
    return {"status": status, "line": line, "seek_line": seek_line(per), "scenarios": per}


def seek_line(per: list[dict[str, Any]]) -> str:
    """The DQN against the lane seeker (`seek`), the scripted driver that asks for the faster
    adjacent lane: where it earns its AVs more reward, where less, where seek did not run.
    Beating keep is weak where keep is all that is possible; this is the sensible driver."""
    beats = [p["scenario"] for p in per if p["dqn_beats_seek"] is True]
    loses = [p["scenario"] for p in per if p["dqn_beats_seek"] is False]
    absent = [p["scenario"] for p in per if p["checked"] and p["dqn_beats_seek"] is None]
    if not beats and not loses:
        return "against the lane seeker: not checked (no seek episodes)"
    parts = []
    if beats:
        parts.append(f"the DQN's AVs earn more reward than under seek in {', '.join(beats)}")
    if loses:
        parts.append(f"no more than under seek in {', '.join(loses)}")
    if absent:
        parts.append(f"seek did not run in {', '.join(absent)}")
    return "against the lane seeker: " + "; ".join(parts)


def _clean(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_clean(v) for v in value]
    return value


def _contributions(b: Benchmark) -> dict[str, dict[str, int]]:
    """Per phase and scenario, the cells of the window (eval: those with both classes present
    once rounded, the ones the λ fit reads)."""
    out: dict[str, dict[str, int]] = {}
    for phase in ("eval", "baseline"):
        c = b.cells.filter(pl.col("phase") == phase)
        if phase == "eval":
            c = c.filter((round_half_up("rho_hv_vpm") >= 1) & (round_half_up("rho_av_vpm") >= 1))
        counts = dict(c.group_by("scenario").agg(n=pl.len()).iter_rows())
        with_episodes = b.episodes.filter(pl.col("phase") == phase)["scenario"].to_list()
        out[phase] = {s: int(counts.get(s, 0)) for s in sorted(set(with_episodes) | set(counts))}
    return out


def segregation_bound(b: Benchmark) -> dict[str, dict[str, Any]]:
    """Per mixed AV share of the run: the segregation bound [veh/h/lane] beside the paper's
    DRL gain, and the fraction of that gain the bound allows (bound / paper); where it cannot be
    formed, `bound` is None and `not_measured` says why."""
    out = {}
    for row in b.segregation.bounds.iter_rows(named=True):
        share = row["av_percent"]
        paper_gain = paper.MAX_FLOW_GAIN_VPH_LANE.get(share)
        bound = row["bound_vph_lane"]
        out[str(share)] = row | {
            "bound": bound,
            "is": SEGREGATION_IS,
            "model_of_the_lanes": "interpolated",
            "baseline_is": "no-control maximum flow, as the max-flow gain's (binned, "
            f"window {b.window})",
            "paper": paper_gain,
            "fraction_of_paper": None if bound is None or not paper_gain else bound / paper_gain,
        }
    return out


def headline(b: Benchmark) -> dict[str, Any]:
    """The headline figures of a `Benchmark` as one JSON-ready object, the paper's beside them."""
    gains = {}
    for row in b.fundamental.gains.iter_rows(named=True):
        share = row["av_percent"]
        if not (b.cells["av_percent"] == share).any():
            continue
        of_share = b.cells.filter(pl.col("av_percent") == share)
        gains[str(share)] = {
            "sim_binned": row["sim_gain_vph_lane"],
            "sim_raw": row["sim_raw_gain_vph_lane"],
            "sim_max_drl": row["sim_max_drl_vph_lane"],
            "sim_max_baseline": row["sim_max_baseline_vph_lane"],
            "model": row["model_gain_vph_lane"],
            "model_is": "the game model's: max CR flow − max 1-pipe flow at λ*",
            "sim_is": "simulated: max DRL flow − max no-control flow",
            "scenarios": {
                p: sorted(of_share.filter(pl.col("phase") == p)["scenario"].unique().to_list())
                for p in ("eval", "baseline")
            },
            "paper": paper.MAX_FLOW_GAIN_VPH_LANE[share],
        }
    pareto = b.pareto
    lam = None
    if b.fit is not None:
        lam = b.fit.to_dict() | lambda_flags(b.fit)
        lam["loss_unit"] = LOSS_UNIT
        lam["loss_is"] = "Σ over density pairs of [Σ_i w_i·|ū_i − û_i(λ)|]², speeds in m/s"
    episodes = episode_regression(b.surplus)
    cell_reg = None
    if b.regression is not None:
        cell_reg = b.regression.to_dict() | {"points": b.surplus_level, "caveat": CELL_CAVEAT}
    eval_scenarios = sorted(
        b.episodes.filter(pl.col("phase") == "eval")["scenario"].unique().to_list()
    )
    return _clean(
        {
            "run": b.run,
            "window": b.window,
            "window_is": WINDOW_TEXT[b.window],
            "surplus_level": b.surplus_level,
            "v0": b.game.hv.v0,
            "scaling_b": list(b.game.b),
            "cells": {p: int((b.cells["phase"] == p).sum()) for p in ("eval", "baseline")},
            "cells_per_scenario": _contributions(b),
            "policy_check": policy_verdict(
                None
                if b.policy is None
                else b.policy.filter(pl.col("scenario").is_in(b.scenarios)),
                eval_scenarios or b.scenarios,
            ),
            "gain_split": gain_split(b.gain_split),
            "lambda": lam,
            "max_flow_gain_vph_lane": gains,
            "segregation_bound_vph_lane": segregation_bound(b),
            "pareto": pareto,
            "pareto_min_tau": {
                "n_scenarios": pareto["n_scenarios"],
                "n_judged": pareto["n_judged"],
                **pareto["min_tau"],
            },
            "surplus_vs_gain": cell_reg,
            "surplus_vs_gain_episodes": episodes.to_dict() if episodes is not None else None,
            "idm_check": b.idm.to_dicts(),
            "lane_changes": b.lane_changes,
            "convergence": b.convergence.to_dicts() if b.convergence is not None else [],
            "paper": {
                "lambda": paper.LAMBDA,
                "mae": [paper.MAE_MPH["HV"], paper.MAE_MPH["AV"], paper.MAE_MPH["weighted"]],
                "mae_unit": "mph",
                "max_flow_gain_vph_lane": {
                    str(k): v for k, v in paper.MAX_FLOW_GAIN_VPH_LANE.items()
                },
                "pareto_min_tau": paper.PARETO_MIN_TAU,
                "surplus_vs_gain": paper.SURPLUS_VS_GAIN,
                "lane_changes": paper.LANE_CHANGES,
            },
        }
    )
