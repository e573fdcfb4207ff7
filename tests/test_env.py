"""collect.env on the real simulation: the PettingZoo API test, the built-in agents' observations,
masks and rewards, episodes recorded row for row like the built-in ones (and read by every
relation and the replay), the Gymnasium wrapper, and the PPO example at smoke size."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import shutil
import warnings
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from conftest import ROOT, run_cli
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

from collect.env import RingEnv, RingGymEnv, agent_name
from collect.mdp import build_states, reward
from collect.profile import Profile, load_profile, profile_from_dict
from collect.scenario import AV
from collect.seeds import eval_seed
from collect.sim import ACTION_KEEP, ACTION_LEFT, action_mask
from lake import read
from lake.catalog import connect
from lake.writer import episode_file, run_json_path
from queries.relations import RELATIONS, fetch

SCENARIO = "d25_av50"  # 47 vehicles, 24 AVs on the smoke ring


def short(sim_s: float = 110.0) -> Profile:
    """The smoke profile with evaluation episodes of `sim_s` (the loading period kept)."""
    p = load_profile("smoke")
    return p.with_overrides(sim=dataclasses.replace(p.sim, sim_s=sim_s))


def test_parallel_api_test_passes_without_warnings() -> None:
    env = RingEnv(short(), SCENARIO)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parallel_api_test(env, num_cycles=1000)
    assert [str(w.message) for w in caught] == []
    env.close()


def test_reset_runs_the_loading_period_and_observes_like_the_builtin_agents() -> None:
    profile = short()
    env = RingEnv(profile, SCENARIO)
    obs, infos = env.reset(seed=7)
    sim, cfg, ring = env.sim, profile.control, profile.ring
    assert env.agents == env.possible_agents == [agent_name(k) for k in range(24)]
    assert infos["av_0"]["t"] == pytest.approx(profile.sim.loading_s, abs=1e-9)
    assert np.array_equal(sim.agents, np.flatnonzero(sim.draws.cls == AV))
    state = env._obs.ring
    states = build_states(state, sim.agents, cfg, ring.lanes, ring.length_m)
    masks = state.possible  # the lanes' actions, less the changes SUMO would refuse
    assert (
        masks[:, ACTION_KEEP].all() and not (masks & ~action_mask(state.lane[sim.agents], 3)).any()
    )
    for k, a in enumerate(env.agents):
        assert obs[a].dtype == np.float32 and np.array_equal(obs[a], states[k])
        assert infos[a]["action_mask"].dtype == np.int8
        assert np.array_equal(infos[a]["action_mask"].astype(bool), masks[k])
        assert infos[a]["veh"] == sim.agents[k]
    ring_state = env.state().reshape(-1, 4)  # the centralised critic's view
    assert env.state_space.contains(env.state()) and len(ring_state) == sim.draws.n == 47
    assert np.allclose(ring_state[:, 0] * ring.length_m, state.pos_m, atol=1e-3)
    assert np.array_equal(ring_state[:, 3] == 1.0, sim.draws.cls == AV)
    # every AV asks for the left lane: those in the leftmost lane keep theirs
    obs, rewards, terms, truncs, infos = env.step(dict.fromkeys(env.agents, ACTION_LEFT))
    state = env._obs.ring
    expected = reward(state, sim.agents, cfg)
    for k, a in enumerate(env.possible_agents):
        parts = infos[a]["reward_parts"]
        assert rewards[a] == float(np.float32(expected[k]))  # float32, as the lake holds it
        assert float(np.float32(parts["speed"] + parts["lane_change"])) == rewards[a]
        assert not terms[a] and not truncs[a]
    steps = 1
    while env.agents:
        obs, rewards, terms, truncs, infos = env.step(dict.fromkeys(env.agents, ACTION_KEEP))
        steps += 1
    assert steps == round((profile.sim.sim_s - profile.sim.loading_s) / profile.sim.step_s)
    assert all(truncs.values()) and not any(terms.values())
    assert infos["av_0"]["t"] == pytest.approx(profile.sim.sim_s, abs=1e-9)
    env.close()


def test_bad_use_is_refused_with_a_message() -> None:
    with pytest.raises(ValueError, match="phase 'warmup'"):
        RingEnv(short(), SCENARIO, "warmup")
    with pytest.raises(ValueError, match="recording is for train, eval"):
        RingEnv(short(), SCENARIO, "baseline", lake=Path("unused"), run="r", policy="p")
    with pytest.raises(ValueError, match="no AVs"):
        RingEnv(short(), "d25_av0")
    with pytest.raises(ValueError, match="run= and policy="):
        RingEnv(short(), SCENARIO, lake=Path("unused"))
    env = RingEnv(short(), SCENARIO)
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
    env.reset(seed=1)
    with pytest.raises(ValueError, match="missing"):
        env.step({"av_0": 0})
    with pytest.raises(ValueError, match="0 \\(keep\\)"):
        env.step(dict.fromkeys(env.agents, 3))
    env.close()


def _steps(lake: Path, run: str, phase: str, episode: int = 0):
    return pq.read_table(episode_file(lake, "steps", run, phase, SCENARIO, episode))


def _record(lake: Path, run: str, phase: str, episode: int = 0) -> dict:
    path = episode_file(lake, "episodes", run, phase, SCENARIO, episode)
    return pq.read_table(path).to_pylist()[0]


def test_recorded_episodes_are_the_builtin_rows_and_every_relation_reads_them(
    smoke_lake: Path, tmp_path: Path
) -> None:
    """The built-in DQN's evaluation episode, driven again through the environment with its
    recorded actions: the same rows (the last row's action aside), rewards and total reward,
    a baseline twin with the built-in's hash; the catalog reads both runs alike."""
    lake = tmp_path / "lake"
    shutil.copytree(smoke_lake, lake, ignore=shutil.ignore_patterns("catalog.duckdb"))
    profile = profile_from_dict(json.loads(run_json_path(lake, "smoke").read_text())["profile"])
    env = RingEnv(profile, SCENARIO, "eval", lake=lake, run="replayed", policy="recorded")
    n_veh = _record(lake, "smoke", "eval")["n_vehicles"]
    actions = read.actions(lake, "smoke", "eval", SCENARIO, 0, n_veh)
    obs, infos = env.reset()  # the eval seed of episode 0, as the built-in's
    assert env.episode_seed == eval_seed(profile, 0) and env.episode == 0
    row = int(np.flatnonzero((actions >= 0).any(axis=1))[0])  # the first control step's row
    while env.agents:
        chosen = actions[row][env.sim.agents]
        obs, *_ = env.step({a: int(chosen[k]) for k, a in enumerate(env.agents)})
        row += 1
    assert row == len(actions) - 1

    builtin, mine = _steps(lake, "smoke", "eval"), _steps(lake, "replayed", "eval")
    assert mine.num_rows == builtin.num_rows
    for name in builtin.column_names:
        a, b = builtin[name].to_numpy(zero_copy_only=False), mine[name].to_numpy(False)
        if name == "action":  # the last row's action is never carried out: keep here
            a, b = a[:-n_veh], b[:-n_veh]
            assert np.all(np.nan_to_num(mine["action"].to_numpy(False)[-n_veh:], nan=0) == 0)
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), name
    builtin_rec, mine_rec = _record(lake, "smoke", "eval"), _record(lake, "replayed", "eval")
    assert mine_rec["total_reward"] == pytest.approx(builtin_rec["total_reward"], rel=1e-12)
    for key in ("seed", "sim_s", "n_vehicles", "n_av", "rows", "lane_changes"):
        assert mine_rec[key] == builtin_rec[key], key
    twin, builtin_twin = _record(lake, "replayed", "baseline"), _record(lake, "smoke", "baseline")
    assert twin["steps_sha256"] == builtin_twin["steps_sha256"]

    # a second episode appends (episode 1, its own seed); an unfinished one leaves no trace
    env.reset()
    assert env.episode == 1 and env.episode_seed == eval_seed(profile, 1)
    env.step(dict.fromkeys(env.agents, ACTION_KEEP))
    env.close()
    assert not episode_file(lake, "episodes", "replayed", "eval", SCENARIO, 1).exists()
    assert not episode_file(lake, "steps", "replayed", "eval", SCENARIO, 1).exists()

    run_cli("ringlake", "catalog", "--lake", str(lake))
    run_cli("lake", "check", "--lake", str(lake))
    with connect(lake) as con:
        policies = dict(con.sql("select run, profile ->> 'policy' from runs").fetchall())
        assert policies == {"smoke": None, "replayed": "recorded"}
        for name in RELATIONS:
            runs = set(fetch(con, name).column("run").to_pylist())
            assert {"smoke", "replayed"} <= runs, name
        macros = con.sql(
            "select function_name from duckdb_functions() "
            "where function_type = 'table_macro' and function_name like 'test_%'"
        ).fetchall()
        assert macros
        for (name,) in macros:
            assert con.sql(f"select count(*) from {name}()").fetchall() == [(0,)], name
    rrd = tmp_path / "replayed.rrd"
    run_cli("viz", "replay", "--lake", str(lake), "--run", "replayed", "--phase", "eval",
            "--scenario", SCENARIO, "--episode", "0", "--out", str(rrd))  # fmt: skip
    assert rrd.stat().st_size > 0


def test_gymnasium_wrapper_one_learner_among_scripted_avs(tmp_path: Path) -> None:
    profile = short()
    check_env(RingGymEnv(profile, SCENARIO, others="random"), skip_render_check=True)
    masks = []  # the possible actions each step, as the scripted AVs saw them

    def right_where_possible(states: np.ndarray, mask: np.ndarray) -> np.ndarray:
        masks.append(mask.copy())
        return np.where(mask[:, 2], 2, 0)

    lake = tmp_path / "lake"
    env = RingGymEnv(
        profile, SCENARIO, agent=3, others=right_where_possible, lake=lake, run="gym", policy="left"
    )
    obs, info = env.reset(seed=5)
    assert obs.shape == env.observation_space.shape and info["veh"] == env.ring.sim.agents[3]
    truncated, steps = False, 0
    while not truncated:
        obs, r, terminated, truncated, info = env.step(ACTION_LEFT)
        assert not terminated and np.isfinite(r)
        steps += 1
    env.close()
    assert [len(m) for m in masks] == [24] * steps
    table = _steps(lake, "gym", "eval").to_pydict()
    row = {int(v): k for k, v in enumerate(env.ring.sim.agents)}
    checked = 0
    columns = (table["t"], table["veh"], table["lane"], table["action"])
    for t, veh, lane, action in zip(*columns, strict=True):
        if action is None or t >= profile.sim.sim_s:  # loading rows, the last row (keep)
            continue
        k = row[veh]
        mask = masks[round((t - profile.sim.loading_s) / profile.sim.step_s)][k]
        assert mask[ACTION_KEEP] and (lane < profile.ring.lanes - 1 or not mask[ACTION_LEFT])
        if k == 3:  # the learner asks left every step; where left is not possible it keeps
            assert action == (ACTION_LEFT if mask[ACTION_LEFT] else ACTION_KEEP)
        else:
            assert action == (2 if mask[2] else ACTION_KEEP)
        checked += 1
    assert checked == steps * 24
    assert any(m[:, 1:].any() for m in masks)  # some change was possible: the mask is not all keep
    assert checked == steps * 24


def test_ppo_example_trains_and_records_at_smoke_size(tmp_path: Path) -> None:
    spec = importlib.util.spec_from_file_location("ppo_ring", ROOT / "examples" / "ppo_ring.py")
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    lake = tmp_path / "lake"
    result = example.main(["--episodes", "2", "--lake", str(lake), "--run", "ppo"])
    assert len(result["train_mean_reward"]) == 2
    assert all(np.isfinite(result["loss"])) and np.isfinite(result["eval_mean_reward"])
    for phase, episodes in (("train", 2), ("eval", 1), ("baseline", 1)):
        for e in range(episodes):
            assert episode_file(lake, "episodes", "ppo", phase, SCENARIO, e).exists()
    assert json.loads(run_json_path(lake, "ppo").read_text())["profile"]["policy"] == (
        example.POLICY
    )
