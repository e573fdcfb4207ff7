"""`train.actors = K`: K environments of one scenario stepped together feed one learner.

K = 1 is the paper's serial protocol: the smoke lake's training episodes equal, hash for hash, a
serial loop written here from the protocol itself on the bare simulation (each control step:
act with the network as it learns, step, store the transition, a TD update every
`train_every_steps` steps from the round's learner generator, the target synced every
`target_sync_updates` updates). K = 2 gives the same lake whatever the number of workers, and a
round cut short resumes to the uninterrupted hashes.
"""

from __future__ import annotations

import dataclasses
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
from conftest import ROOT, run_cli

from collect.checkpoint import checkpoints
from collect.dqn import Learner, ReplayBuffer, epsilon, epsilon_greedy, learning_rate
from collect.dqn import update as td_step
from collect.mdp import build_states, encode_states, neighbour_slots, observe, random_valid
from collect.profile import load_profile
from collect.seeds import learner_rng, network_seed, seed_episode, train_seed
from collect.sim import ACTION_KEEP, NO_ACTION, RingSim
from collect.steps import StepRows
from collect.train import train_scenario
from lake import delta
from lake.writer import StepsHasher, retract_episode

SMOKE = load_profile("smoke")


def _train_hashes(lake: Path, run: str) -> dict[tuple[str, int], str]:
    """(scenario, episode) -> steps_sha256 of every committed training episode."""
    found = {}
    for f in delta.committed_files(lake, "episodes"):
        if f.run == run and f.phase == "train":
            record = pq.read_table(f.path(lake, "episodes"))
            found[(f.scenario, f.episode)] = record["steps_sha256"][0].as_py()
    return found


def _spread(n: int, agents: np.ndarray, chosen: np.ndarray, r: np.ndarray):
    action = np.full(n, NO_ACTION, np.int8)
    rewards = np.full(n, np.nan, np.float32)
    action[agents], rewards[agents] = chosen, r
    return action, rewards


def serial_protocol_hashes(profile, scenario: str) -> list[str]:
    """The steps hashes of a scenario's training by the serial protocol, from its parts."""
    cfg, control, ring = profile.dqn, profile.control, profile.ring
    torch.set_num_threads(cfg.torch_threads)
    learner = Learner.new(cfg, control.state_size, network_seed(profile, scenario))
    buffer = ReplayBuffer(cfg.buffer_size, control.state_size)
    hashes = []
    for e in range(profile.train.episodes):
        warm = e < profile.train.warmup_episodes
        eps = 1.0 if warm else epsilon(e, cfg.epsilon_start, cfg.epsilon_end,
                                       cfg.epsilon_decay_episodes)  # fmt: skip
        learner.set_learning_rate(
            learning_rate(e, cfg.learning_rate, cfg.lr_decay, cfg.lr_decay_every_episodes)
        )
        rng = seed_episode(train_seed(profile, e))
        minibatches = learner_rng(train_seed(profile, e))
        hasher = StepsHasher()
        with RingSim(profile, scenario, profile.train.sim_s, controlled=True) as sim:
            state = sim.reset(train_seed(profile, e))
            n, agents = sim.draws.n, sim.agents
            rows = StepRows(sim.draws.cls, e, profile.lake.row_group_rows)
            while state.possible is None:  # loading
                rows.append(state, None, None)
                state = sim.step(None)
            obs, mask, r = observe(state, agents, control, ring.lanes, ring.length_m)
            steps = 0
            while not sim.done:
                chosen = epsilon_greedy(learner.online, obs, mask, eps, rng)  # act
                action, rewards = _spread(n, agents, chosen, r)
                rows.append(state, action, rewards)
                state = sim.step(action)  # step
                obs2, mask2, r2 = observe(state, agents, control, ring.lanes, ring.length_m)
                buffer.add(obs, chosen.astype(np.int64), r2, obs2, mask2)  # store
                steps += 1
                if not warm and steps % cfg.train_every_steps == 0:
                    loss = td_step(learner, buffer, cfg, minibatches)  # learn
                    if loss is not None and learner.updates % cfg.target_sync_updates == 0:
                        learner.target.load_state_dict(learner.online.state_dict())  # sync
                obs, mask, r = obs2, mask2, r2
            keep = np.full(len(agents), ACTION_KEEP, np.int8)  # the last row: keep
            rows.append(state, *_spread(n, agents, keep, r))
            hasher.update(rows.take())
        hashes.append(hasher.hexdigest())
    return hashes


def test_one_actor_is_the_serial_protocol(smoke_lake: Path) -> None:
    """The smoke lake (train.actors absent: 1) holds exactly the serial protocol's episodes."""
    assert SMOKE.train.actors == 1
    lake = _train_hashes(smoke_lake, "smoke")
    expected = serial_protocol_hashes(SMOKE, "d25_av50")
    assert [lake[("d25_av50", e)] for e in range(SMOKE.train.episodes)] == expected


def _collect_command(profile: Path, lake: Path, workers: int) -> list[str]:
    return ["collect", "run", "--profile", str(profile), "--lake", str(lake), "--run", "smoke",
            "--phases", "train,eval", "--workers", str(workers)]  # fmt: skip


@pytest.fixture(scope="module")
def two_actors(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(the smoke profile with `train.actors = 2`, its lake collected with one worker)."""
    folder = tmp_path_factory.mktemp("actors")
    text = (ROOT / "collect" / "profiles" / "smoke.toml").read_text()
    profile = folder / "smoke_k2.toml"
    profile.write_text(text.replace("[train]\n", "[train]\nactors = 2\n"))
    lake = folder / "w1"
    run_cli(*_collect_command(profile, lake, workers=1))
    return profile, lake


def test_two_actors_give_the_same_lake_whatever_the_workers(
    two_actors: tuple[Path, Path], smoke_lake: Path, tmp_path: Path
) -> None:
    profile, one = two_actors
    two = tmp_path / "w2"
    run_cli(*_collect_command(profile, two, workers=2))
    hashes = _train_hashes(one, "smoke")
    assert len(hashes) == 2 * SMOKE.train.episodes
    assert hashes == _train_hashes(two, "smoke")
    # rounds of two: checkpoints after episodes 2 and 3; the learner updated in every round
    # after the warm-up, and the rounds' policy is not the serial one's
    assert [n for n, _ in checkpoints(one, "smoke", "d70_av75")] == [2, 3]
    serial = _train_hashes(smoke_lake, "smoke")
    assert any(hashes[key] != serial[key] for key in hashes)
    records = [
        pq.read_table(f.path(one, "episodes")).to_pylist()[0]
        for f in delta.committed_files(one, "episodes")
        if f.phase == "train" and f.episode >= SMOKE.train.warmup_episodes
    ]
    assert all(r["mean_loss"] is not None and r["learning_rate"] for r in records)
    evals = [f for f in delta.committed_files(two, "episodes") if f.phase == "eval"]
    assert len(evals) == 2 * SMOKE.eval.episodes


def test_two_actors_killed_and_resumed_give_the_uninterrupted_lake(
    two_actors: tuple[Path, Path], tmp_path: Path
) -> None:
    """SIGKILL of the whole collection (learner and actor processes) at a seeded random moment
    after its first training commit, then a rerun: the uninterrupted hashes."""
    profile, whole = two_actors
    lake = tmp_path / "lake"
    command = [sys.executable, "-m", *_collect_command(profile, lake, workers=2)]
    proc = subprocess.Popen(command, cwd=ROOT, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    deadline = time.time() + 300
    while not _train_tokens(lake):
        assert time.time() < deadline and proc.poll() is None, "the run ended before the kill"
        time.sleep(0.05)
    # a little later, at a seeded moment: short, as on a free machine the whole smoke training
    # takes about 2 s after its first commit
    time.sleep(random.Random(20251215).uniform(0.0, 0.2))
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    cut = _train_tokens(lake)
    assert 0 < len(cut) < 2 * SMOKE.train.episodes, "the kill came after the training"
    run_cli(*_collect_command(profile, lake, workers=2))
    assert _train_hashes(lake, "smoke") == _train_hashes(whole, "smoke")
    assert {k: v for k, v in _train_tokens(lake).items() if k in cut} == cut  # not rewritten


def _train_tokens(lake: Path) -> dict[tuple[str, int], str]:
    """(scenario, episode) -> the writer token of every committed training episode."""
    if not (lake / "episodes" / "_delta_log").exists():
        return {}
    return {
        (f.scenario, f.episode): f.token
        for f in delta.committed_files(lake, "episodes")
        if f.phase == "train"
    }


def test_a_round_cut_short_resumes_to_the_uninterrupted_hashes(tmp_path: Path) -> None:
    """Episode 2 of a round (2, 3) committed, 3 not: the round is played again from the
    checkpoint after episode 2's predecessors, episode 2 checked and kept, 3 committed."""
    profile = dataclasses.replace(
        SMOKE,
        name="resume",
        scenarios=("d25_av50",),
        train=dataclasses.replace(SMOKE.train, episodes=4, actors=2),
    )
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    for lake in (whole, cut):
        train_scenario(profile, lake, "resume", "d25_av50")
    expected = _train_hashes(whole, "resume")
    assert retract_episode(cut, "resume", "train", "d25_av50", 3)
    kept = {f.episode: f.token for f in delta.committed_files(cut, "episodes")}
    results = train_scenario(profile, cut, "resume", "d25_av50")
    assert [r is None for r in results] == [True, True, True, False]
    assert _train_hashes(cut, "resume") == expected
    after = {f.episode: f.token for f in delta.committed_files(cut, "episodes")}
    assert {e: after[e] for e in kept} == kept  # episode 2 not rewritten


def all_pairs_states(s, agents, cfg, lanes: int, ring_m: float) -> np.ndarray:
    """The state vectors as `build_states` built them before it sorted once (main until issue
    11): the k nearest by a partition, then a lexsort by (distance, vehicle index); encoded
    alike (`encode_states`)."""
    n_slots = neighbour_slots(cfg.state_size)
    m = len(agents)
    out = np.zeros((m, cfg.state_size), dtype=np.float32)
    x, y = s.x_m, s.y_m
    d2 = np.square(x[agents, None] - x[None, :]) + np.square(y[agents, None] - y[None, :])
    d2[np.arange(m), agents] = np.inf
    d2[d2 > cfg.sensing_radius_m**2] = np.inf
    k = min(n_slots, d2.shape[1])
    nearest = (
        np.argpartition(d2, k - 1, axis=1)[:, :k]
        if k < d2.shape[1]
        else np.tile(np.arange(d2.shape[1]), (m, 1))
    )
    near_d2 = np.take_along_axis(d2, nearest, axis=1)
    rank = np.lexsort((nearest, near_d2), axis=1)
    order = np.take_along_axis(nearest, rank, axis=1)
    present = np.isfinite(np.take_along_axis(near_d2, rank, axis=1))
    return encode_states(s, agents, order, present, cfg, lanes, ring_m, out)


def test_states_from_one_sort_equal_the_all_pairs_ones_bit_for_bit() -> None:
    """On real rings (the smoke scenarios, AVs changing lane at random), both encodings, and a
    state with more slots than vehicles."""
    rng = np.random.default_rng(11)
    compared = 0
    for scenario in SMOKE.scenarios:
        with RingSim(SMOKE, scenario, 160.0, controlled=True) as sim:
            state = sim.reset(train_seed(SMOKE, 0))
            while not sim.done:
                action = None
                if state.possible is not None:
                    action = np.full(sim.draws.n, NO_ACTION, np.int8)
                    action[sim.agents] = random_valid(state.possible, rng)
                if sim.k % 10 == 0:
                    for cfg in (
                        SMOKE.control,
                        dataclasses.replace(SMOKE.control, state_encoding="absolute"),
                        dataclasses.replace(SMOKE.control, state_size=4 + 5 * 150),
                        dataclasses.replace(SMOKE.control, sensing_radius_m=30.0),
                    ):
                        args = (state, sim.agents, cfg, SMOKE.ring.lanes, SMOKE.ring.length_m)
                        new, old = build_states(*args), all_pairs_states(*args)
                        assert new.tobytes() == old.tobytes()
                        compared += 1
                state = sim.step(action)
    assert compared >= 2 * 4 * 15
