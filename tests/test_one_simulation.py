"""One simulation per process (issue 23 points 10 and 11, docs/reliability.md), on the real
libsumo at smoke size: a second live `RingSim` is refused in one line, and every way an episode
ends frees libsumo for the next; a second live `RingEnv` moves to a process of its own, where it
sees what it would see alone, hash for hash; so two environments stepped alternately, SB3's
`DummyVecEnv` with two copies and PettingZoo's `parallel_seed_test` work."""

from __future__ import annotations

import dataclasses
import io
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from pettingzoo.test import parallel_seed_test
from stable_baselines3.common.vec_env import DummyVecEnv

import ringlake  # noqa: F401 - registers ringlake/Ring-v0
from collect.child import Child, ChildDied
from collect.env import Observation, RingEnv
from collect.mdp import random_valid
from collect.profile import Profile, load_profile
from collect.sim import ProcessSim, RingSim, SimulationBusy, simulation_holder
from lake import read
from lake.writer import StepsHasher
from ringlake import ring_v0

SCENARIO = "d25_av50"  # 47 vehicles, 24 AVs on the smoke ring
SIM_S = 110.0  # [s] the smoke loading period (100 s) and 10 control steps
SEED = 3


def short() -> Profile:
    """The smoke profile with evaluation episodes of SIM_S."""
    p = load_profile("smoke")
    return p.with_overrides(sim=dataclasses.replace(p.sim, sim_s=SIM_S))


def observed(obs: Observation) -> tuple[np.ndarray, ...]:
    """What an agent is given at a control step: observations, rewards, possible actions."""
    return obs.states.copy(), obs.reward.copy(), obs.mask.copy()


def same(a: tuple[np.ndarray, ...], b: tuple[np.ndarray, ...]) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def alone(seed: int, **kwargs: object) -> list[tuple[np.ndarray, ...]]:
    """One environment's whole episode, all by itself, every AV keeping its lane."""
    env = RingEnv(short(), SCENARIO, **kwargs)
    obs = env.reset_arrays(seed)
    seen = [observed(obs)]
    while not obs.truncated:
        obs = env.step_arrays(np.zeros(len(obs.mask), np.int64))
        seen.append(observed(obs))
    env.close()
    return seen


def test_a_second_live_simulation_is_refused_in_one_line_until_the_first_closes() -> None:
    profile = short()
    first = RingSim(profile, SCENARIO, SIM_S, controlled=True)
    second = RingSim(profile, SCENARIO, SIM_S, controlled=True)
    reference = first.reset(SEED)
    with pytest.raises(SimulationBusy) as refused:
        second.reset(SEED)
    message = str(refused.value)
    assert "\n" not in message and "one simulation per process" in message
    for way_out in ("close that environment", "SubprocVecEnv", "SuperSuit", "process=True"):
        assert way_out in message
    assert simulation_holder() is first
    first.step(None)  # the refusal left the first one's episode as it was
    first.close()
    assert simulation_holder() is None
    state = second.reset(SEED)
    assert np.array_equal(state.pos_m, reference.pos_m)
    # an environment told to stay in this process is refused the same way
    pinned = RingEnv(profile, SCENARIO, process=False)
    with pytest.raises(SimulationBusy):
        pinned.reset(seed=SEED)
    assert simulation_holder() is second
    second.close()
    pinned.reset(seed=SEED)
    pinned.close()
    assert simulation_holder() is None


def test_every_way_an_episode_ends_frees_libsumo_for_the_next(tmp_path: Path) -> None:
    profile = short()
    with RingSim(profile, SCENARIO, SIM_S, controlled=True) as sim:
        reference = sim.reset(SEED)

    def next_reset_works() -> None:
        with RingSim(profile, SCENARIO, SIM_S, controlled=True) as sim:
            assert np.array_equal(sim.reset(SEED).pos_m, reference.pos_m)
        assert simulation_holder() is None

    # an episode run to its end (`_finish` closes SUMO)
    alone(SEED, process=False)
    next_reset_works()

    # an episode that raised mid-episode (`_abort`), and one closed mid-episode
    def fail(episode: int, t: float | None) -> None:
        raise KeyError("the writer failed")

    env = RingEnv(profile, SCENARIO, progress=fail, process=False)
    with pytest.raises(KeyError):
        env.reset_arrays(SEED)
    next_reset_works()
    env = RingEnv(profile, SCENARIO, process=False)
    env.reset(seed=SEED)
    env.close()
    next_reset_works()

    # a simulation dropped mid-episode, and one dropped in a reference cycle: collected, and
    # their SUMO, still loaded, closed before the next starts
    dropped = RingSim(profile, SCENARIO, SIM_S, controlled=True)
    dropped.reset(SEED + 1)
    del dropped
    next_reset_works()
    cyclic = RingSim(profile, SCENARIO, SIM_S, controlled=True)
    cyclic.itself = cyclic
    cyclic.reset(SEED + 1)
    del cyclic
    next_reset_works()

    # a recording evaluation plays its baseline twin here first, then its own episode, twice
    env = RingEnv(profile, SCENARIO, lake=tmp_path / "lake", run="r", policy="p", process=False)
    for episode in (0, 1):
        obs = env.reset_arrays(SEED + episode)
        while not obs.truncated:
            obs = env.step_arrays(np.zeros(len(obs.mask), np.int64))
        assert read.record(tmp_path / "lake", "r", "baseline", SCENARIO, episode) is not None
        assert read.record(tmp_path / "lake", "r", "eval", SCENARIO, episode) is not None
    env.close()
    next_reset_works()


def test_two_environments_stepped_alternately_see_what_each_sees_alone() -> None:
    """Point 10: libsumo holds one simulation per process; the second environment's reset
    replaced the first's, which then stepped the second's ring, silently (environment 0, step
    1 on the code before). The second now runs in a process of its own."""
    expected = [alone(SEED), alone(SEED + 1)]
    envs = [RingEnv(short(), SCENARIO), RingEnv(short(), SCENARIO)]
    obs = [env.reset_arrays(seed) for env, seed in zip(envs, (SEED, SEED + 1), strict=True)]
    for step in range(len(expected[0])):  # reset, then 10 control steps
        for k, env in enumerate(envs):
            if step > 0:
                obs[k] = env.step_arrays(np.zeros(len(obs[k].mask), np.int64))
            assert same(observed(obs[k]), expected[k][step]), f"environment {k}, step {step}"
    assert obs[0].truncated and obs[1].truncated
    assert type(envs[0].sim) is RingSim and isinstance(envs[1].sim, ProcessSim)
    for env in envs:
        env.close()
    assert simulation_holder() is None


def test_a_simulation_in_a_process_of_its_own_hashes_as_in_this_one() -> None:
    runs = {}
    for process in (False, True):
        env = RingEnv(short(), SCENARIO, process=process)
        hasher, rng = StepsHasher(), np.random.default_rng(SEED)
        obs = env.reset_arrays(SEED, write=hasher.update)
        seen = [observed(obs)]
        while not obs.truncated:
            obs = env.step_arrays(random_valid(obs.mask, rng))
            seen.append(observed(obs))
        record = {k: v for k, v in env.finished.record.items() if k != "wall_s"}
        runs[process] = (hasher.hexdigest(), seen, record, env.finished.vehicles, env.sim.k)
        assert isinstance(env.sim, ProcessSim) == process
        env.close()
    (digest, seen, record, vehicles, k), there = runs[False], runs[True]
    assert there[0] == digest  # the steps' hash, the lake's `steps_sha256`
    assert all(same(a, b) for a, b in zip(seen, there[1], strict=True))
    assert there[2] == record and there[3].equals(vehicles) and there[4] == k
    assert record["lane_changes"] > 0  # the random actions changed lanes: a real comparison


def test_pettingzoo_parallel_seed_test_passes() -> None:
    """Point 11: two environments of one process, reset with the same seed and stepped with
    the same actions, give the same observations, rewards and infos."""
    parallel_seed_test(lambda: ring_v0.parallel_env(profile=short(), scenario=SCENARIO))
    assert simulation_holder() is None


def test_sb3_dummy_vec_env_with_two_copies_sees_what_each_copy_sees_alone() -> None:
    def make() -> gymnasium.Env:
        return gymnasium.make("ringlake/Ring-v0", profile=short(), scenario=SCENARIO)

    expected = []
    for seed in (SEED, SEED + 1):  # DummyVecEnv seeds copy k with seed + k
        env = make()
        obs, _ = env.reset(seed=seed)
        seen = [obs]
        for _ in range(9):
            obs, *_ = env.step(1)  # left, where possible
            seen.append(obs)
        expected.append(np.stack(seen))
        env.close()
    vec = DummyVecEnv([make, make])
    vec.seed(SEED)
    seen = [vec.reset()]
    for _ in range(9):
        obs, rewards, dones, _ = vec.step(np.ones(2, np.int64))
        assert not dones.any()
        seen.append(obs)
    *_, dones, _ = vec.step(np.ones(2, np.int64))
    assert dones.all()  # both truncated at the time limit, together
    seen = np.stack(seen, axis=1)
    assert np.array_equal(seen[0], expected[0]) and np.array_equal(seen[1], expected[1])
    vec.close()


def test_a_child_answers_each_call_after_one_was_interrupted() -> None:
    """A call interrupted in this process (Ctrl-C) before its answer was read leaves that answer
    in the pipe: the next call reads past it, to its own."""
    child = Child(io.StringIO, ())
    child.send("write", "ring")  # its answer (4, the characters written) never read
    assert child.call("getvalue") == "ring"
    assert child.call("write", "lake") == 4
    child.stop()
    with pytest.raises(ChildDied):
        child.call("getvalue")
