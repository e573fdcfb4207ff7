"""Bringing one's own agents and tools (docs/agents.md), on the real simulation, lake and
catalog: the Gymnasium registry id and the PettingZoo module, bounded observation spaces, the
one reward convention (the environment's reward is the lake's), environment runs with their
comparator twins (`policy_check` filled), `run_compare` and `ringlake compare` against numpy
and scipy, and `ringlake sql --format`."""

from __future__ import annotations

import csv
import dataclasses
import importlib.util
import io
import json
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import polars as pl
import pyarrow.parquet as pq
import pytest
import yaml
from conftest import ROOT, run_cli
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test
from scipy import stats

import ringlake
from collect.env import RingEnv
from collect.mdp import observation_bounds, random_valid
from collect.profile import Profile, load_profile
from lake.catalog import connect
from queries.relations import fetch
from ringlake import ring_v0
from ringlake.__main__ import main as ringlake_main

SCENARIO = "d25_av50"  # 47 vehicles, 24 AVs on the smoke ring


def short(sim_s: float = 110.0, **control: object) -> Profile:
    """The smoke profile with evaluation episodes of `sim_s` (the loading period kept)."""
    p = load_profile("smoke")
    return p.with_overrides(
        sim=dataclasses.replace(p.sim, sim_s=sim_s),
        control=dataclasses.replace(p.control, **control),
    )


def test_registry_id_makes_the_gymnasium_wrapper_and_check_env_passes_quietly() -> None:
    assert ringlake.ENV_ID == "ringlake/Ring-v0"
    env = gymnasium.make("ringlake/Ring-v0", scenario=SCENARIO, profile=short(), others="random")
    assert env.spec.id == "ringlake/Ring-v0"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)  # with a spec: seeding determinism too
    assert [str(w.message) for w in caught] == []
    space = env.observation_space
    assert np.isfinite(space.low).all() and np.isfinite(space.high).all()
    env.close()


def test_pettingzoo_module_gives_the_parallel_and_the_aec_environment() -> None:
    parallel = ring_v0.parallel_env(profile=short(), scenario=SCENARIO)
    assert isinstance(parallel, RingEnv) and len(parallel.possible_agents) == 24
    parallel.close()
    aec = ring_v0.env(profile=short(), scenario=SCENARIO)
    api_test(aec, num_cycles=20)
    aec.close()


@pytest.mark.parametrize("encoding", ["relative", "absolute", "lanes"])
def test_observation_space_holds_every_observation_of_sampled_episodes(encoding: str) -> None:
    """Random possible actions (lane changes happen) on both smoke scenarios, the sparse and
    the dense: every AV's observation and the ring's state lie within their spaces, which are
    bounded."""
    profile = short(160.0, state_encoding=encoding)
    low, high = observation_bounds(profile.control, profile.ring, profile.vehicles)
    assert np.isfinite(low).all() and np.isfinite(high).all() and (low < high).all()
    rng = np.random.default_rng(0)
    changes = 0
    for scenario in profile.scenarios:
        env = RingEnv(profile, scenario)
        obs, infos = env.reset(seed=1)
        while env.agents:
            assert all(env.observation_space(a).contains(obs[a]) for a in env.agents)
            assert env.state_space.contains(env.state())
            masks = np.array([infos[a]["action_mask"] for a in env.agents], bool)
            chosen = random_valid(masks, rng)
            obs, _, _, _, infos = env.step(dict(zip(env.agents, map(int, chosen), strict=True)))
            changes += sum(i["reward_parts"]["lane_change"] != 0 for i in infos.values())
        assert all(env.observation_space(a).contains(o) for a, o in obs.items())
        env.close()
    assert changes > 0


def _lake_rewards(lake: Path, run: str) -> pl.DataFrame:
    return (
        pl.scan_delta(str(lake / "steps"))
        .filter((pl.col("run") == run) & (pl.col("phase") == "eval"))
        .filter(pl.col("reward").is_not_null())
        .select("episode", "t", "veh", "reward")
        .collect()
    )


def test_the_environment_returns_the_reward_the_lake_records(tmp_path: Path) -> None:
    """One convention: the reward of the step that arrives at t is returned by that step and
    recorded on the row at t, as float32, bit for bit; the first control row (t = loading_s)
    holds the reward of the loading period's last step, which no step returns."""
    profile, lake = short(), tmp_path / "lake"
    env = RingEnv(profile, SCENARIO, lake=lake, run="r", policy="random", baselines=False)
    returned = {}
    rng = np.random.default_rng(3)
    obs, infos = env.reset()
    while env.agents:
        masks = np.array([infos[a]["action_mask"] for a in env.agents], bool)
        chosen = dict(zip(env.agents, map(int, random_valid(masks, rng)), strict=True))
        obs, rewards, _, _, infos = env.step(chosen)
        for a, r in rewards.items():
            returned[(infos[a]["t"], infos[a]["veh"])] = r
    env.close()
    rows = _lake_rewards(lake, "r")
    loading = profile.sim.loading_s
    recorded = {
        (t, v): r for t, v, r in rows.select("t", "veh", "reward").iter_rows() if t > loading
    }
    assert len(returned) == 24 * 10 and recorded.keys() == returned.keys()
    assert all(recorded[k] == returned[k] for k in returned)  # exactly: float32 both
    assert rows.filter(pl.col("t") == loading).height == 24  # the loading's last step's reward


@pytest.fixture(scope="module")
def two_env_runs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A lake with two environment runs of two evaluation episodes each on the built-in seeds:
    `mine` (random possible actions) and `keeper` (never change lane), each with its baseline
    and comparator twins; the catalog built."""
    lake = tmp_path_factory.mktemp("agents") / "lake"
    profile = short(130.0)
    for run, policy in (("mine", "random"), ("keeper", "keep")):
        env = ring_v0.parallel_env(
            profile=profile, scenario=SCENARIO, lake=lake, run=run, policy=policy
        )
        rng = np.random.default_rng(11)
        for _ in range(2):
            obs, infos = env.reset()
            while env.agents:
                masks = np.array([infos[a]["action_mask"] for a in env.agents], bool)
                acts = random_valid(masks, rng) if policy == "random" else np.zeros(len(masks))
                obs, _, _, _, infos = env.step(dict(zip(env.agents, map(int, acts), strict=True)))
        env.close()
    run_cli("ringlake", "catalog", "--lake", str(lake))
    return lake


def test_environment_runs_get_comparator_twins_and_policy_check(two_env_runs: Path) -> None:
    with connect(two_env_runs) as con:
        check = {r["run"]: r for r in fetch(con, "policy_check").to_pylist()}
        hashes = fetch(con, "episode_records").to_pylist()
    assert set(check) == {"mine", "keeper"}
    for row in check.values():
        assert (row["n_eval"], row["n_keep"], row["n_random"], row["n_seek"]) == (2, 2, 2, 2)
        assert row["keep_diff"] is not None and row["dqn_beats_keep"] is not None
    assert check["keeper"]["same_as_keep"] is True and check["keeper"]["keep_diff"] == 0.0
    by = {(r["run"], r["phase"], r["episode"]): r["steps_sha256"] for r in hashes}
    for phase in ("baseline", "keep", "random", "seek"):  # the twins are the same episodes
        assert all(by[("mine", phase, e)] == by[("keeper", phase, e)] for e in (0, 1))


def test_requests_never_carried_out_leave_a_run_the_same_as_keep(tmp_path: Path) -> None:
    """At d70_av75 under mode 768 with the mask off, random requests are recorded in `action`
    and SUMO carries none out: the steps hashes differ from keep's, the vehicles move alike.
    `policy_check` then says the DQN and random are keep's (no lane change was possible), not
    a failed tie (repro_assertive's d70_av25 read "FAILED" so)."""
    lake = tmp_path / "lake"
    env = ring_v0.parallel_env(
        profile=short(130.0, mask_unsafe_changes=False),
        scenario="d70_av75",
        lake=lake,
        run="asker",
        policy="random",
    )
    rng = np.random.default_rng(3)
    for _ in range(2):
        obs, infos = env.reset()
        while env.agents:
            masks = np.array([infos[a]["action_mask"] for a in env.agents], bool)
            acts = random_valid(masks, rng)
            obs, _, _, _, infos = env.step(dict(zip(env.agents, map(int, acts), strict=True)))
    env.close()
    run_cli("ringlake", "catalog", "--lake", str(lake))
    with connect(lake) as con:
        records = {(r["phase"], r["episode"]): r for r in fetch(con, "episode_records").to_pylist()}
        requests = dict(
            con.sql("select phase, count(*) filter (action > 0) from steps group by all").fetchall()
        )
        (check,) = fetch(con, "policy_check").to_pylist()
    assert requests["eval"] > 100 and requests["random"] > 100 and requests["keep"] == 0
    for phase in ("eval", "random"):
        for e in (0, 1):
            mine, keep = records[(phase, e)], records[("keep", e)]
            assert mine["steps_sha256"] != keep["steps_sha256"]  # the requests differ
            assert mine["lane_changes"] == keep["lane_changes"]  # none carried out
            assert mine["total_reward"] == keep["total_reward"]
    assert check["same_as_keep"] is True and check["random_same_as_keep"] is True
    assert check["keep_diff"] == 0.0 and check["random_diff"] == 0.0


def _per_episode(lake: Path, run: str, phase: str, loading: float) -> pl.DataFrame:
    steps = pl.scan_delta(str(lake / "steps")).filter(
        (pl.col("run") == run) & (pl.col("phase") == phase) & (pl.col("t") >= loading)
    )
    return (
        steps.group_by("episode", "cls")
        .agg(
            pl.col("speed_mps").cast(pl.Float64).mean().alias("speed"),
            pl.col("reward").cast(pl.Float64).sum().alias("reward"),
        )
        .sort("episode", "cls")
        .collect()
    )


def test_run_compare_pairs_by_seed_and_matches_numpy_and_scipy(two_env_runs: Path) -> None:
    lake, loading = two_env_runs, short().sim.loading_s
    with connect(lake) as con:
        rows = fetch(con, "run_compare", runs=["keeper", "mine"]).to_pylist()
    got = {(r["run_a"], r["phase_a"], r["run_b"], r["phase_b"], r["cls"]): r for r in rows}
    same = got[("keeper", "eval", "mine", "keep", "AV")]  # keep against keep: nothing differs
    assert same["n_pairs"] == 2 and same["speed_diff_mps"] == 0.0 and same["reward_diff"] == 0.0
    assert same["same_ring"] and same["same_reward"] and same["policy_a"] == "keep"
    a, b = (
        _per_episode(lake, "mine", "eval", loading),
        _per_episode(lake, "keeper", "eval", loading),
    )
    for cls in ("AV", "HV"):
        r = got[("mine", "eval", "keeper", "eval", cls)]
        assert r["policy_a"] == "random" and r["policy_b"] == "keep" and r["n_pairs"] == 2
        xa = a.filter(pl.col("cls") == cls)["speed"].to_numpy()
        xb = b.filter(pl.col("cls") == cls)["speed"].to_numpy()
        d = xa - xb
        assert r["speed_diff_mps"] == pytest.approx(d.mean(), rel=1e-9)
        assert r["speed_diff_se_mps"] == pytest.approx(d.std(ddof=1) / np.sqrt(2), rel=1e-9)
        assert r["speed_t"] == pytest.approx(stats.ttest_rel(xa, xb).statistic, rel=1e-9)
        if cls == "AV":
            ra = a.filter(pl.col("cls") == cls)["reward"].to_numpy()
            rb = b.filter(pl.col("cls") == cls)["reward"].to_numpy()
            assert r["reward_diff"] == pytest.approx((ra - rb).mean(), rel=1e-6)
        else:
            assert r["reward_diff"] is None
        assert r["lane_changes_a"] > r["lane_changes_b"] if cls == "AV" else True
    # the CLI: the same rows with scipy's two-sided p of the paired t test, as CSV
    out = run_cli("ringlake", "compare", "--lake", str(lake), "--run", "mine", "--run", "keeper",
                  "--format", "csv").stdout  # fmt: skip
    table = list(csv.DictReader(io.StringIO(out)))
    assert {(r["phase_b"], r["cls"]) for r in table} == {
        (p, c) for p in ("baseline", "eval", "keep", "random", "seek") for c in ("AV", "HV")
    }
    row = next(r for r in table if r["phase_b"] == "eval" and r["cls"] == "AV")
    xa = a.filter(pl.col("cls") == "AV")["speed"].to_numpy()
    xb = b.filter(pl.col("cls") == "AV")["speed"].to_numpy()
    assert float(row["speed_p"]) == pytest.approx(stats.ttest_rel(xa, xb).pvalue, rel=1e-9)
    keep = next(r for r in table if r["phase_b"] == "keep" and r["cls"] == "AV")
    assert keep["run_b"] == "keeper" and keep["policy_a"] == "random"


def _main(capsys: pytest.CaptureFixture, *argv: str) -> tuple[int, str, str]:
    """`ringlake ARGV` in this process (the real CLI, without a new interpreter's start-up):
    (exit code, stdout, stderr). argparse's refusals exit through SystemExit."""
    try:
        code = ringlake_main(list(argv))
    except SystemExit as e:
        code = e.code
    out, err = capsys.readouterr()
    return code, out, err


def test_compare_refuses_bad_input_in_one_line(
    two_env_runs: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    lake = str(two_env_runs)
    for args, says in (
        (["--run", "mine", "--run", "nobody"], "--run nobody: no such run"),
        (["--run", "Bad Name"], "--run"),
        (["--run", "mine", "--tau", "1.5"], "--tau 1.5: must be in [0, 1)"),
        (["--run", "mine", "--format", "parquet"], "needs --output"),
    ):
        code, out, err = _main(capsys, "compare", "--lake", lake, *args)
        assert code == 2 and out == "", args
        assert len(err.strip().splitlines()) == 1 and says in err, err
    out = tmp_path / "c.parquet"
    code, _, _ = _main(capsys, "compare", "--lake", lake, "--run", "mine", "--run", "keeper",
                       "--format", "parquet", "--output", str(out))  # fmt: skip
    assert code == 0 and pq.read_table(out).num_rows == 10


def test_sql_exports_csv_json_and_parquet(
    two_env_runs: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    lake = str(two_env_runs)
    csv_file = tmp_path / "x.csv"
    run_cli("ringlake", "sql", "--lake", lake, "--format", "csv", "--output", str(csv_file),
            "select 1 as x, 'a,b' as y")  # fmt: skip
    assert csv_file.read_bytes() == b'x,y\r\n1,"a,b"\r\n'  # RFC 4180, CRLF line ends
    query = "select run, n_eval, keep_diff from policy_check() order by run"
    code, out, _ = _main(capsys, "sql", "--lake", lake, "--format", "json", query)
    rows = json.loads(out)
    assert code == 0 and [r["run"] for r in rows] == ["keeper", "mine"] and rows[0]["n_eval"] == 2
    parquet = tmp_path / "check.parquet"
    code, _, _ = _main(capsys, "sql", "--lake", lake, "--format", "parquet", "--output",
                       str(parquet), query)  # fmt: skip
    assert code == 0 and pq.read_table(parquet).to_pylist() == rows
    for args, says in (
        (["--format", "parquet", query], "needs --output"),
        (["--format", "csv", "--output", str(tmp_path / "no" / "x.csv"), query], "does not exist"),
        (["--format", "csv", "--output", str(tmp_path / "bad.csv"), "select * from nothing"], ""),
        (["--format", "xml", query], "--format"),
    ):
        code, out, err = _main(capsys, "sql", "--lake", lake, *args)
        assert code == 2 and out == "" and says in err, (args, err)
        assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "bad.csv").exists()


def test_collect_set_is_checked_like_the_profile_and_recorded(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    lake = tmp_path / "lake"
    for setting, says in (
        ("sim.sim_s=abc", "--set sim.sim_s=abc: sim.sim_s = 'abc': must be a number"),
        ("sim.nope=1", "--set sim.nope=1: sim.nope: unknown key; allowed:"),
        ("sim_s", "must be section.key=value"),
        ("control.state_encoding=bogus", "must be one of relative, absolute, lanes"),
        ("a.b.c=1", "must be section.key=value"),
    ):
        code, out, err = _main(capsys, "collect", "--profile", "smoke", "--lake", str(lake),
                               "--set", setting)  # fmt: skip
        assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, setting
        assert says in err, err
    assert not lake.exists()  # nothing written
    args = ("ringlake", "collect", "--profile", "smoke", "--lake", str(lake), "--run", "short",
            "--scenarios", SCENARIO, "--phases", "baseline", "--workers", "1",
            "--set", "sim.sim_s=110", "--set", "control.state_encoding=lanes")  # fmt: skip
    run_cli(*args)
    snapshot = json.loads((lake / "runs" / "run=short" / "run.json").read_text())["profile"]
    assert snapshot["settings"] == ["sim.sim_s=110", "control.state_encoding=lanes"]
    assert snapshot["sim"]["sim_s"] == 110.0 and snapshot["control"]["state_encoding"] == "lanes"
    again = run_cli(*args).stdout  # the same settings resume (nothing to do)
    assert "0 episode(s) written, 2 already committed" in again
    code, out, err = _main(capsys, *args[1:-1], "control.state_encoding=relative")
    assert code == 2 and "different profile" in err


def test_every_command_help_says_what_it_does_its_defaults_and_an_example(
    capsys: pytest.CaptureFixture,
) -> None:
    for command in ("collect", "catalog", "audit", "sql", "shell", "check", "summary",
                    "compare", "report", "replay"):  # fmt: skip
        code, out, _ = _main(capsys, command, "--help")
        assert code == 0 and "examples:\n  " in out and "default" in out, command
        assert len(out.split("\n\n")[1]) > 60, command  # a description before the options


def test_licence_and_citation_name_the_project_and_the_paper() -> None:
    root = Path(__file__).resolve().parent.parent
    assert (
        "Apache License\n                           Version 2.0" in (root / "LICENSE").read_text()
    )
    cff = yaml.safe_load((root / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0" and cff["license"] == "Apache-2.0"
    assert cff["title"].startswith("ringlake") and cff["authors"]
    (paper,) = cff["references"]
    assert [a["family-names"] for a in paper["authors"]] == ["Chen", "Li", "Zhang"]
    assert paper["identifiers"][0]["value"] == "arXiv:2511.04883"
    assert paper["url"] == "https://arxiv.org/abs/2511.04883"


def _scalars(folder: Path) -> dict[str, list[tuple[int, float]]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(folder))
    acc.Reload()
    return {tag: [(e.step, e.value) for e in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}


def test_training_writes_tensorboard_events_that_are_a_view_of_the_lake(tmp_path: Path) -> None:
    """The smoke training of one scenario with its events and, as another run, without them:
    the same training episodes hash for hash; the events hold every TD update and every
    episode's values as the lake's records have them."""
    lake = tmp_path / "lake"
    base = ("ringlake", "collect", "--profile", "smoke", "--lake", str(lake), "--scenarios",
            SCENARIO, "--phases", "train", "--workers", "1")  # fmt: skip
    run_cli(*base, "--run", "with")
    run_cli(*base, "--run", "without", "--no-tensorboard")
    assert not (lake / "runs" / "run=without" / "tensorboard").exists()
    with connect(lake) as con:
        records = fetch(con, "episode_records").to_pylist()
    by_run = {r["run"]: {} for r in records}
    for r in records:
        by_run[r["run"]][r["episode"]] = r
    assert sorted(by_run["with"]) == [0, 1, 2]
    for e, r in by_run["with"].items():
        assert r["steps_sha256"] == by_run["without"][e]["steps_sha256"]
    folder = lake / "runs" / "run=with" / "tensorboard" / f"scenario={SCENARIO}"
    episodes, updates = _scalars(folder / "episodes"), _scalars(folder / "updates")
    for e, r in by_run["with"].items():
        assert dict(episodes["total_reward"])[e] == pytest.approx(r["total_reward"], rel=1e-6)
        assert dict(episodes["return_per_av"])[e] == pytest.approx(
            r["total_reward"] / r["n_av"], rel=1e-6
        )
        assert dict(episodes["epsilon"])[e] == pytest.approx(r["epsilon"], rel=1e-6)
        assert dict(episodes["lane_changes"])[e] == r["lane_changes"]
    trained = [e for e, r in by_run["with"].items() if r["mean_loss"] is not None]
    assert trained and all(dict(episodes["mean_loss"])[e] > 0 for e in trained)
    assert sorted(dict(episodes["mean_q"])) == trained  # the episodes that made updates
    steps = [s for s, _ in updates["loss"]]
    assert steps == list(range(1, len(steps) + 1)) and len(steps) > 0  # every update, once
    assert [s for s, _ in updates["td_error"]] == steps == [s for s, _ in updates["q"]]
    losses = [v for _, v in updates["loss"]]
    first = by_run["with"][trained[0]]["mean_loss"]  # the round's mean over its updates
    per_episode = len(steps) // len(trained)
    assert np.mean(losses[:per_episode]) == pytest.approx(first, rel=1e-5)


def test_sb3_example_trains_through_the_registry_id_and_compares(tmp_path: Path) -> None:
    """SB3's DQN in a SubprocVecEnv of two copies, briefly; one evaluation episode recorded
    with its twins, compared by `run_compare` with its own comparators."""
    spec = importlib.util.spec_from_file_location("sb3_ring", ROOT / "examples" / "sb3_ring.py")
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    lake = tmp_path / "lake"
    result = example.main(["--timesteps", "200", "--envs", "2", "--eval-episodes", "1",
                           "--lake", str(lake), "--run", "sb3"])  # fmt: skip
    assert len(result["eval_mean_reward"]) == 1 and np.isfinite(result["eval_mean_reward"][0])
    snapshot = json.loads((lake / "runs" / "run=sb3" / "run.json").read_text())["profile"]
    assert snapshot["policy"] == example.POLICY
    arms = {(r["phase_b"], r["cls"]): r for r in result["compare"]}
    assert set(arms) == {
        (p, c) for p in ("baseline", "keep", "random", "seek") for c in ("AV", "HV")
    }
    assert all(r["n_pairs"] == 1 and r["policy_a"] == example.POLICY for r in arms.values())
    assert arms[("keep", "AV")]["reward_diff"] is not None
