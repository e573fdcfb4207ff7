"""The loops: a scenario's DQN training, and its baseline and evaluation episodes, into the lake.

Training a scenario is one job, read top to bottom in `train_scenario`, in rounds of
`train.actors` = K episodes. K = 1 is the paper's serial protocol (`train_episode`): per episode
one seeding block, the epsilon and learning-rate schedules, then the simulation's steps, each of
which observes the AVs' states and rewards, `store`s the AVs' transitions in the shared buffer,
chooses their actions (`act`, epsilon-greedy) and makes a TD `update`. With K > 1 a round
(`train_round`) is K episodes played at once by K actors (`collect.actors`, one simulation per
process) with the same weights and each its own seed, then the learner's part of each in episode
order (`learn`: its transitions into the buffer step by step, an update every `train_every_steps`
decisions, as the serial loop makes them, minibatches from the episode's `learner_rng`), then the
checkpoint, then the commits. The first `warmup_episodes` act at random and make no updates
(their transitions fill the buffer).

Resume equals uninterrupted. After each round the learner's small state (networks, optimiser,
update count, transitions stored per episode) is checkpointed BEFORE the round's episodes are
committed, the latest two kept; a committed episode is never rewritten. A training that died
resumes at the first round not wholly committed, from the checkpoint written before that round,
and refills the replay buffer from the lake: the committed episodes whose transitions the buffer
still held are re-simulated with their recorded actions (SUMO is deterministic given the seed
and the commands), which gives bit for bit the states the live loop built, and each
re-simulation is checked against its episode's `steps_sha256`. A round's episodes depend only on
the round's weights and their seeds, so those of a round cut short that were committed are
played again to the same hashes (checked) and not rewritten. Every other random draw comes from
the episode's own seed, so nothing else needs saving.

Baseline episodes run without control and evaluation episodes run the final checkpoint greedily,
each with its evaluation seed (the same for every twin); an evaluation names its checkpoint in
its episodes record. The comparators `keep` (action 0 every step) and `random` (a uniformly
random possible action each step, drawn from the episode's seeded generator) run on the same
seeds under the DQN's lane-change mode, with the DQN's reward recorded on their AV rows.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import torch

from collect.actors import Actors, ProcessActors
from collect.checkpoint import (
    final_checkpoint,
    load_checkpoint,
    remove_checkpoints_after,
    save_checkpoint,
)
from collect.dqn import (
    Learner,
    ReplayBuffer,
    epsilon,
    epsilon_greedy,
    learning_rate,
    observe,
    q_network,
    random_valid,
    update,
)
from collect.profile import Profile
from collect.scenario import AV
from collect.seeds import eval_seed, learner_rng, network_seed, seed_episode, train_seed
from collect.sim import ACTION_KEEP, NO_ACTION, RingSim
from collect.steps import StepRows, vehicles_table
from lake.writer import (
    AlreadyCommitted,
    EpisodeWriter,
    StepsHasher,
    episode_file,
    episode_record,
    is_committed,
    steps_sha256,
)

Progress = Callable[[int, float | None], None]  # (episode, simulated time, None when done)
# An AV policy: (states, possible actions, the episode's generator) -> one action per AV (int8).
Policy = Callable[[np.ndarray, np.ndarray, np.random.Generator], np.ndarray]
PROGRESS_EVERY_S = 50.0  # simulated seconds between progress reports


class TrainingError(RuntimeError):
    """A training that cannot resume: its replay buffer cannot be rebuilt from the lake."""


def train_scenario(
    profile: Profile,
    lake: Path,
    run: str,
    scenario: str,
    progress: Progress | None = None,
    actors: Actors | None = None,
) -> list[dict[str, Any] | None]:
    """Train (or resume training) one scenario in rounds of `train.actors` episodes; one result
    per episode, None where committed. With more than one actor and no `actors` given, the
    round's episodes run in processes of this machine (`ProcessActors`)."""
    cfg, n, k = profile.dqn, profile.train.episodes, profile.train.actors
    torch.set_num_threads(cfg.torch_threads)
    learner = Learner.new(cfg, network_seed(profile, scenario))
    buffer = ReplayBuffer(cfg.buffer_size, cfg.state_size)
    stored: list[int] = []  # transitions each training episode added to the buffer
    start = 0
    while start < n and is_committed(lake, run, "train", scenario, start):
        start += 1
    if start == n:
        return [None] * n
    start -= start % k  # a round is the unit of resume: one cut short is played again
    if start > 0:  # resume: the learner as it was after `start` episodes, the buffer from the lake
        stored = load_checkpoint(lake, run, scenario, start, learner)
        refill_buffer(profile, lake, run, scenario, stored, buffer)
    remove_checkpoints_after(lake, run, scenario, start)  # written, but not their round
    results: list[dict[str, Any] | None] = [None] * start

    if k == 1:  # the paper's serial protocol: the AVs act with the network as it learns
        for e in range(start, n):
            results.append(
                train_episode(profile, lake, run, scenario, e, learner, buffer, stored, progress)
            )
        return results
    with contextlib.nullcontext(actors) if actors else ProcessActors(k) as actors:
        for first in range(start, n, k):  # a round: k episodes played at once, then learnt
            episodes = range(first, min(first + k, n))
            results += train_round(
                profile, lake, run, scenario, episodes, learner, buffer, stored, actors, progress
            )
    return results


def exploration(profile: Profile, episode: int) -> tuple[bool, float, float]:
    """(warm-up, epsilon, learning rate) of a training episode: the schedules."""
    cfg = profile.dqn
    warm = episode < profile.train.warmup_episodes
    decay = cfg.epsilon_decay_episodes
    eps = 1.0 if warm else epsilon(episode, cfg.epsilon_start, cfg.epsilon_end, decay)
    lr = learning_rate(episode, cfg.learning_rate, cfg.lr_decay, cfg.lr_decay_every_episodes)
    return warm, eps, lr


def train_episode(
    profile: Profile,
    lake: Path,
    run: str,
    scenario: str,
    e: int,
    learner: Learner,
    buffer: ReplayBuffer,
    stored: list[int],
    progress: Progress | None,
) -> dict[str, Any] | None:
    """One episode of the serial protocol (`train.actors` = 1): each step observes, stores,
    acts and updates; then the checkpoint, then the commit. The result, None if committed."""
    cfg, ring = profile.dqn, profile.ring
    warm, eps, lr = exploration(profile, e)
    learner.set_learning_rate(lr)
    # seeding: SUMO and the vehicle draws from the seed in reset, all else from rng
    seed = train_seed(profile, e)
    rng = seed_episode(seed)
    wall0 = time.perf_counter()
    sim = RingSim(profile, scenario, profile.train.sim_s, controlled=True)
    writer = EpisodeWriter(lake, run, "train", scenario, e, profile.lake.compression_level)
    with sim, writer:
        state = sim.reset(seed)
        agents, n_veh = sim.agents, sim.draws.n
        rows = StepRows(sim.draws.cls, e, profile.lake.row_group_rows)
        prev_obs = prev_action = None
        losses: list[float] = []
        total_reward, decisions, stored_now = 0.0, 0, 0
        while True:
            action = rewards = None
            if state.t >= profile.sim.loading_s:  # the AVs decide from here on
                obs, mask, r = observe(state, agents, cfg, ring.lanes, ring.length_m)
                total_reward += float(r.sum())
                if prev_obs is not None:  # store (s_{t-1}, a_{t-1}, r_t, s_t)
                    buffer.add(prev_obs, prev_action, r, obs, mask)
                    stored_now += len(agents)
                chosen = epsilon_greedy(learner.online, obs, mask, eps, rng)  # act
                prev_obs, prev_action = obs, chosen.astype(np.int64)
                decisions += 1
                if not warm and decisions % cfg.train_every_steps == 0:
                    loss = update(learner, buffer, cfg, rng)  # update
                    if loss is not None:
                        losses.append(loss)
                action, rewards = per_vehicle(n_veh, agents, chosen, r)
            rows.append(state, action, rewards)
            if rows.full:
                writer.write_steps(rows.take())
            if progress is not None and sim.k % _progress_steps(profile) == 0:
                progress(e, state.t)
            if sim.done:
                break
            state = sim.step(action)
        if rows.used:
            writer.write_steps(rows.take())
        stored.append(stored_now)
        save_checkpoint(lake, run, scenario, e + 1, learner, stored)  # before the commit
        record = _record(profile, "train", sim, seed, rows, wall0) | {
            "total_reward": total_reward,
            "mean_loss": float(np.mean(losses)) if losses else None,
            "epsilon": eps,
            "learning_rate": None if warm else lr,
        }
        try:
            writer.commit(vehicles_table(sim.draws, sim.ids, e), record)
        except AlreadyCommitted:  # a retried job's first attempt committed it: the same episode
            result = None
        else:
            result = {"rows": writer.rows, "wall_s": record["wall_s"]}
    if progress is not None:
        progress(e, None)
    return result


@dataclass(frozen=True)
class Act:
    """What an actor needs to play a training episode of a round (`play_training_episode`)."""

    profile: Profile
    scenario: str
    episode: int
    weights: dict[str, np.ndarray]  # the online network's at the round's start
    epsilon: float


@dataclass
class Played:
    """An actor's training episode: its lake rows, and per decision step the AVs' states,
    possible actions, rewards and chosen actions, for the learner."""

    episode: int
    batches: list[pa.RecordBatch]
    vehicles: pa.Table
    record: dict[str, Any]
    obs: np.ndarray  # float32 [decisions, AVs, state_size]
    mask: np.ndarray  # bool [decisions, AVs, 3]
    reward: np.ndarray  # float64 [decisions, AVs]
    action: np.ndarray  # int8 [decisions, AVs]


def train_round(
    profile: Profile,
    lake: Path,
    run: str,
    scenario: str,
    episodes: range,
    learner: Learner,
    buffer: ReplayBuffer,
    stored: list[int],
    actors: Actors,
    progress: Progress | None,
) -> list[dict[str, Any] | None]:
    """One round of `train.actors` episodes: played at once by the actors with the round's
    weights, then the learner's updates for them in episode order, the checkpoint, and the
    commits (an episode committed before a kill is played again, checked, not rewritten)."""
    weights = {k: v.detach().numpy().copy() for k, v in learner.online.state_dict().items()}
    acts = [Act(profile, scenario, e, weights, exploration(profile, e)[1]) for e in episodes]
    played = actors.play(acts)
    for episode in played:  # in episode order
        stored.append(learn(profile, learner, buffer, episode))
    save_checkpoint(lake, run, scenario, episodes.stop, learner, stored)  # before the commits
    results = []
    for episode in played:
        results.append(commit_played(profile, lake, run, scenario, episode))
        if progress is not None:
            progress(episode.episode, None)
    return results


def play_training_episode(act: Act, progress: Progress | None = None) -> Played:
    """An actor's training episode: the AVs act epsilon-greedily with the round's weights (no
    update), from the episode's seed as in the serial protocol; nothing is written."""
    profile, e = act.profile, act.episode
    cfg, ring = profile.dqn, profile.ring
    torch.set_num_threads(cfg.torch_threads)
    online = q_network(cfg)
    online.load_state_dict({k: torch.tensor(v) for k, v in act.weights.items()})
    seed = train_seed(profile, e)
    rng = seed_episode(seed)
    wall0 = time.perf_counter()
    sim = RingSim(profile, act.scenario, profile.train.sim_s, controlled=True)
    batches: list[pa.RecordBatch] = []
    seen: list[tuple[np.ndarray, ...]] = []  # (states, possible actions, rewards, actions)
    with sim:
        state = sim.reset(seed)
        agents, n_veh = sim.agents, sim.draws.n
        rows = StepRows(sim.draws.cls, e, profile.lake.row_group_rows)
        while True:
            action = rewards = None
            if state.t >= profile.sim.loading_s:
                obs, mask, r = observe(state, agents, cfg, ring.lanes, ring.length_m)
                chosen = epsilon_greedy(online, obs, mask, act.epsilon, rng)  # act
                seen.append((obs, mask, r, chosen))
                action, rewards = per_vehicle(n_veh, agents, chosen, r)
            rows.append(state, action, rewards)
            if rows.full:
                batches.append(rows.take())
            if progress is not None and sim.k % _progress_steps(profile) == 0:
                progress(e, state.t)
            if sim.done:
                break
            state = sim.step(action)
        if rows.used:
            batches.append(rows.take())
    obs, mask, reward, action = (np.stack(part) for part in zip(*seen, strict=True))
    record = _record(profile, "train", sim, seed, rows, wall0) | {
        "total_reward": float(reward.sum()),
        "epsilon": act.epsilon,
    }
    vehicles = vehicles_table(sim.draws, sim.ids, e)
    return Played(e, batches, vehicles, record, obs, mask, reward, action)


def learn(profile: Profile, learner: Learner, buffer: ReplayBuffer, played: Played) -> int:
    """The learner's part of an actor's episode: its transitions into the buffer step by step,
    an update every `train_every_steps` decisions as the serial loop makes them, minibatches
    from the episode's learner generator (`learner_rng`). Sets the record's learning columns;
    returns the transitions stored."""
    cfg, e = profile.dqn, played.episode
    warm, _, lr = exploration(profile, e)
    learner.set_learning_rate(lr)
    rng = learner_rng(train_seed(profile, e))
    wall0 = time.perf_counter()
    obs, mask, reward, action = played.obs, played.mask, played.reward, played.action
    losses: list[float] = []
    for d in range(len(obs)):
        if d > 0:  # store (s_{t-1}, a_{t-1}, r_t, s_t)
            buffer.add(obs[d - 1], action[d - 1].astype(np.int64), reward[d], obs[d], mask[d])
        if not warm and (d + 1) % cfg.train_every_steps == 0:
            loss = update(learner, buffer, cfg, rng)  # update
            if loss is not None:
                losses.append(loss)
    played.record |= {
        "mean_loss": float(np.mean(losses)) if losses else None,
        "learning_rate": None if warm else lr,
        "wall_s": played.record["wall_s"] + time.perf_counter() - wall0,
    }
    return (len(obs) - 1) * obs.shape[1] if len(obs) else 0


def commit_played(
    profile: Profile, lake: Path, run: str, scenario: str, played: Played
) -> dict[str, Any] | None:
    """Commit an actor's episode; one committed before (a redone round) must hash the same."""
    e = played.episode
    if is_committed(lake, run, "train", scenario, e):
        recorded = episode_record(lake, run, "train", scenario, e)["steps_sha256"]
        if steps_sha256(played.batches) != recorded:
            raise TrainingError(
                f"train {scenario} episode {e}: played again in its round, its steps differ "
                "from the lake's; the training cannot resume"
            )
        return None
    level = profile.lake.compression_level
    with EpisodeWriter(lake, run, "train", scenario, e, level) as writer:
        for batch in played.batches:
            writer.write_steps(batch)
        try:
            writer.commit(played.vehicles, played.record)
        except AlreadyCommitted:  # a retried job's first attempt committed it: the same episode
            return None
    return {"rows": writer.rows, "wall_s": played.record["wall_s"]}


def per_vehicle(
    n_vehicles: int, agents: np.ndarray, chosen: np.ndarray, r: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The AVs' actions and rewards spread over all vehicles (NO_ACTION and NaN for the rest)."""
    action = np.full(n_vehicles, NO_ACTION, np.int8)
    rewards = np.full(n_vehicles, np.nan, np.float32)
    action[agents], rewards[agents] = chosen, r
    return action, rewards


def refill_buffer(
    profile: Profile, lake: Path, run: str, scenario: str, stored: list[int], buffer: ReplayBuffer
) -> None:
    """Put back into `buffer` the transitions it held after the committed training episodes,
    each at its place in the ring, by re-simulating the newest episodes with their recorded
    actions (their states are the live loop's, bit for bit; the steps hashes prove it)."""
    capacity = buffer.capacity
    first = len(stored)
    while first > 0 and sum(stored[first:]) < capacity:
        first -= 1  # the oldest episode with a transition still in the buffer
    buffer._next = sum(stored[:first]) % capacity
    for e in range(first, len(stored)):
        resimulated, recorded = resimulate_training_episode(profile, lake, run, scenario, e, buffer)
        if resimulated != recorded:
            raise TrainingError(
                f"train {scenario} episode {e}: re-simulated with its recorded actions, its steps "
                "differ from the lake's; the replay buffer cannot be rebuilt"
            )
    if buffer._next != sum(stored) % capacity:
        raise TrainingError(f"train {scenario}: the rebuilt buffer does not end where it did")
    buffer.size = min(sum(stored), capacity)


def resimulate_training_episode(
    profile: Profile,
    lake: Path,
    run: str,
    scenario: str,
    episode: int,
    buffer: ReplayBuffer | None = None,
) -> tuple[str, str]:
    """Re-simulate a committed training episode with its recorded actions, storing its
    transitions in `buffer` if given; (steps hash re-simulated, steps hash recorded)."""
    cfg, ring = profile.dqn, profile.ring
    seed = train_seed(profile, episode)
    sim = RingSim(profile, scenario, profile.train.sim_s, controlled=True)
    hasher = StepsHasher()
    with sim:
        state = sim.reset(seed)
        agents, n_veh = sim.agents, sim.draws.n
        actions, recorded = recorded_actions(lake, run, "train", scenario, episode, n_veh)
        rows = StepRows(sim.draws.cls, episode, profile.lake.row_group_rows)
        prev_obs = prev_action = None
        row = 0  # the state's row in `actions`
        while True:
            action = rewards = None
            if state.t >= profile.sim.loading_s:
                obs, mask, r = observe(state, agents, cfg, ring.lanes, ring.length_m)
                if buffer is not None and prev_obs is not None:
                    buffer.add(prev_obs, prev_action, r, obs, mask)
                chosen = actions[row][agents]
                prev_obs, prev_action = obs, chosen.astype(np.int64)
                action, rewards = per_vehicle(n_veh, agents, chosen, r)
            rows.append(state, action, rewards)
            row += 1
            if rows.full:
                hasher.update(rows.take())
            if sim.done:
                break
            state = sim.step(action)
        if rows.used:
            hasher.update(rows.take())
    return hasher.hexdigest(), recorded


def recorded_actions(
    lake: Path, run: str, phase: str, scenario: str, episode: int, n_vehicles: int
) -> tuple[np.ndarray, str]:
    """(actions [steps, vehicles] int8, NO_ACTION where null; steps_sha256) of an episode."""
    record = pq.read_table(episode_file(lake, "episodes", run, phase, scenario, episode))
    steps = episode_file(lake, "steps", run, phase, scenario, episode)
    action = pq.read_table(steps, columns=["action"])["action"].fill_null(NO_ACTION)
    # rows are written step by step, vehicle by vehicle
    matrix = action.to_numpy().astype(np.int8).reshape(-1, n_vehicles)
    return matrix, record["steps_sha256"][0].as_py()


def evaluation_episode(
    profile: Profile,
    lake: Path,
    run: str,
    phase: str,
    scenario: str,
    episode: int,
    progress: Progress | None = None,
) -> dict[str, Any] | None:
    """One baseline (no control), evaluation (the final checkpoint, greedy) or comparator
    (`keep`, `random`) episode with its evaluation seed; None if it is already committed."""
    if is_committed(lake, run, phase, scenario, episode):
        return None
    policy, name = COMPARATORS.get(phase), None
    if phase == "eval":
        learner = Learner.new(profile.dqn, network_seed(profile, scenario))
        name = final_checkpoint(lake, run, scenario, profile.train.episodes, learner)
        policy = greedy(learner)
    seed = eval_seed(profile, episode)
    wall0 = time.perf_counter()
    level = profile.lake.compression_level
    with EpisodeWriter(lake, run, phase, scenario, episode, level) as writer:
        sim, rows, total_reward = play_evaluation(
            profile, scenario, episode, seed, policy, writer.write_steps, progress
        )
        record = _record(profile, phase, sim, seed, rows, wall0)
        if policy is not None:
            record["total_reward"] = total_reward
        if phase == "eval":
            record |= {"epsilon": 0.0, "checkpoint": name}
        try:
            writer.commit(vehicles_table(sim.draws, sim.ids, episode), record)
        except AlreadyCommitted:  # another writer of the same episode was first: skip it
            return None
    if progress is not None:
        progress(episode, None)
    return {"rows": writer.rows, "wall_s": record["wall_s"]}


def greedy(learner: Learner) -> Policy:
    """The trained DQN (`eval`): each AV's best possible action."""

    def act(obs: np.ndarray, mask: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return epsilon_greedy(learner.online, obs, mask, 0.0, rng)

    return act


def keep_lane(obs: np.ndarray, mask: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """`keep`: no AV ever asks for a lane change (action 0 every step)."""
    return np.full(len(mask), ACTION_KEEP, np.int8)


def uniform_random(obs: np.ndarray, mask: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """`random`: a uniformly random possible action per AV, from the episode's generator."""
    return random_valid(mask, rng).astype(np.int8)


# The phases whose AV policy needs no training: the comparators of the trained DQN.
COMPARATORS: dict[str, Policy] = {"keep": keep_lane, "random": uniform_random}


def play_evaluation(
    profile: Profile,
    scenario: str,
    episode: int,
    seed: int,
    policy: Policy | None,
    write: Callable[[pa.RecordBatch], None],
    progress: Progress | None = None,
) -> tuple[RingSim, StepRows, float]:
    """Simulate an evaluation-seed episode: the AVs act by `policy` from the loading period on
    (the greedy DQN, `keep` or `random`), or not at all (None: the baseline twin). Each record
    batch of steps goes to `write`; (simulation, rows, total AV reward)."""
    cfg, ring = profile.dqn, profile.ring
    torch.set_num_threads(cfg.torch_threads)
    rng = seed_episode(seed)
    sim = RingSim(profile, scenario, profile.sim.sim_s, controlled=policy is not None)
    with sim:
        state = sim.reset(seed)
        agents, n_veh = sim.agents, sim.draws.n
        rows = StepRows(sim.draws.cls, episode, profile.lake.row_group_rows)
        total_reward = 0.0
        while True:
            action = rewards = None
            if policy is not None and state.t >= profile.sim.loading_s:
                obs, mask, r = observe(state, agents, cfg, ring.lanes, ring.length_m)
                total_reward += float(r.sum())
                chosen = policy(obs, mask, rng)  # act
                action, rewards = per_vehicle(n_veh, agents, chosen, r)
            rows.append(state, action, rewards)
            if rows.full:
                write(rows.take())
            if progress is not None and sim.k % _progress_steps(profile) == 0:
                progress(episode, state.t)
            if sim.done:
                break
            state = sim.step(action)
        if rows.used:
            write(rows.take())
    return sim, rows, total_reward


def _progress_steps(profile: Profile) -> int:
    return max(1, round(PROGRESS_EVERY_S / profile.sim.step_s))


def _record(
    profile: Profile, phase: str, sim: RingSim, seed: int, rows: StepRows, wall0: float
) -> dict[str, Any]:
    """The episodes record's columns that every phase has (learning columns null)."""
    return {
        "seed": seed,
        "sim_s": profile.episode_s(phase),
        "step_s": profile.sim.step_s,
        "n_vehicles": sim.draws.n,
        "n_av": int((sim.draws.cls == AV).sum()),
        "lane_changes": rows.lane_changes,
        "wall_s": time.perf_counter() - wall0,
        "total_reward": None,
        "mean_loss": None,
        "epsilon": None,
        "learning_rate": None,
        "checkpoint": None,
    }
