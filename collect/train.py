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

Fleets (`collect.fleets`): where the profile declares several, each network (a dqn fleet's own,
or the one its fleets share) has its own learner, buffer and checkpoints, learns from its fleets'
AVs only, and is updated at the same steps as the others, in declaration order, from the same
generator; `keep` and `random` fleets act as the comparators of those names. A checkpoint is
written per network before the commit, and a resume loads each and rebuilds each buffer.

Baseline episodes run without control and evaluation episodes run the final checkpoint greedily,
each with its evaluation seed (the same for every twin); an evaluation names its checkpoint in
its episodes record (each network's, comma-separated, where there are several). The comparators
`keep` (action 0 every step) and `random` (a uniformly random possible action each step, drawn
from the episode's seeded generator) drive every AV, on the same seeds under the DQN's
lane-change mode, with the DQN's reward recorded on their AV rows.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator, Sequence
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
from collect.dqn import Learner, QNetwork, epsilon, learning_rate, observe, q_network, update
from collect.fleets import (
    SCRIPTED,
    FleetLearner,
    Policy,
    act,
    fleet_key,
    fleet_policies,
    greedy,
    new_learners,
)
from collect.profile import Profile
from collect.scenario import AV
from collect.seeds import eval_seed, learner_rng, network_seed, seed_episode, train_seed
from collect.sim import NO_ACTION, RingSim, StepState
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
PROGRESS_EVERY_S = 50.0  # simulated seconds between progress reports


class TrainingError(RuntimeError):
    """A training that cannot resume: its replay buffer cannot be rebuilt from the lake."""


class EpisodeSteps:
    """The one stepping loop of every episode (training, re-simulation, actor, evaluation):
    from the ring's first state after `reset`, each step records every vehicle's row (each full
    record batch to `write`) and steps on. From the end of the loading period, where the AVs
    decide, iterating yields what they see at each step, (states, possible actions, rewards),
    and the caller answers with `act(chosen)` before the next step is simulated (`state` is
    the ring's state at the step last yielded):

        steps = EpisodeSteps(sim, state, rows, write)
        for obs, mask, r in steps:
            steps.act(policy(obs, mask))
    """

    def __init__(
        self,
        sim: RingSim,
        state: StepState,
        rows: StepRows,
        write: Callable[[pa.RecordBatch], None],
        decides: bool = True,
        progress: Progress | None = None,
    ) -> None:
        self.sim, self.state, self.rows, self.write = sim, state, rows, write
        self.decides, self.progress = decides, progress
        self._chosen: np.ndarray | None = None

    def act(self, chosen: np.ndarray) -> None:
        """The AVs' actions at the step just yielded (one per AV, in `sim.agents` order)."""
        self._chosen = chosen

    def __iter__(self) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        sim, rows, state = self.sim, self.rows, self.state
        profile = sim.profile
        cfg, ring = profile.dqn, profile.ring
        agents = sim.agents
        every = _progress_steps(profile)
        while True:
            self.state = state  # the step's state, for callers that read more of it
            action = rewards = None
            if self.decides and state.t >= profile.sim.loading_s:  # the AVs decide from here on
                obs, mask, r = observe(state, agents, cfg, ring.lanes, ring.length_m)
                self._chosen = None
                yield obs, mask, r
                if self._chosen is None:
                    raise RuntimeError(f"no action for the AVs at t = {state.t:g} s: call act()")
                action, rewards = per_vehicle(sim.draws.n, agents, self._chosen, r)
            rows.append(state, action, rewards)
            if rows.full:
                self.write(rows.take())
            if self.progress is not None and sim.k % every == 0:
                self.progress(rows.episode, state.t)
            if sim.done:
                break
            state = sim.step(action)
        if rows.used:
            self.write(rows.take())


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
    nets = new_learners(profile, scenario)  # one per network of the fleets
    start = 0
    while start < n and is_committed(lake, run, "train", scenario, start):
        start += 1
    if start == n:
        return [None] * n
    start -= start % k  # a round is the unit of resume: one cut short is played again
    if start > 0:  # resume: the learners as they were after `start` episodes, buffers from the lake
        for net in nets:
            net.stored = load_checkpoint(lake, run, scenario, start, net.learner, net.key)
        refill_buffers(profile, lake, run, scenario, nets)
    for net in nets:  # written, but not their round
        remove_checkpoints_after(lake, run, scenario, start, net.key)
    results: list[dict[str, Any] | None] = [None] * start

    if k == 1:  # the paper's serial protocol: the AVs act with the networks as they learn
        for e in range(start, n):
            results.append(train_episode(profile, lake, run, scenario, e, nets, progress))
        return results
    with contextlib.nullcontext(actors) if actors else ProcessActors(k) as actors:
        for first in range(start, n, k):  # a round: k episodes played at once, then learnt
            episodes = range(first, min(first + k, n))
            results += train_round(profile, lake, run, scenario, episodes, nets, actors, progress)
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
    nets: list[FleetLearner],
    progress: Progress | None,
) -> dict[str, Any] | None:
    """One episode of the serial protocol (`train.actors` = 1): each step observes, stores
    (each network its fleets' transitions), acts (each fleet by its policy) and updates (each
    network); then the checkpoints, then the commit. The result, None if committed."""
    cfg = profile.dqn
    warm, eps, lr = exploration(profile, e)
    for net in nets:
        net.learner.set_learning_rate(lr)
    policies = fleet_policies(profile, {n.network: greedy(n.learner.online, eps) for n in nets})
    # seeding: SUMO and the vehicle draws from the seed in reset, all else from rng
    seed = train_seed(profile, e)
    rng = seed_episode(seed)
    wall0 = time.perf_counter()
    sim = RingSim(profile, scenario, profile.train.sim_s, controlled=True)
    writer = EpisodeWriter(lake, run, "train", scenario, e, profile.lake.compression_level)
    with sim, writer:
        state = sim.reset(seed)
        agents = sim.agents
        av_fleet = sim.draws.fleet[agents]
        mine = [net.rows(profile, av_fleet) for net in nets]  # each network's AV rows
        rows = StepRows(sim.draws.cls, e, profile.lake.row_group_rows)
        prev_obs = prev_action = None
        losses: list[float] = []
        total_reward, decisions = 0.0, 0
        stored_now = [0] * len(nets)
        steps = EpisodeSteps(sim, state, rows, writer.write_steps, True, progress)
        for obs, mask, r in steps:
            total_reward += float(r.sum())
            if prev_obs is not None:  # store (s_{t-1}, a_{t-1}, r_t, s_t)
                for j, (net, m) in enumerate(zip(nets, mine, strict=True)):
                    net.buffer.add(prev_obs[m], prev_action[m], r[m], obs[m], mask[m])
                    stored_now[j] += len(m)
            chosen = act(policies, av_fleet, obs, mask, rng)  # act
            steps.act(chosen)
            prev_obs, prev_action = obs, chosen.astype(np.int64)
            decisions += 1
            if not warm and decisions % cfg.train_every_steps == 0:
                for net in nets:
                    loss = update(net.learner, net.buffer, cfg, rng)  # update
                    if loss is not None:
                        losses.append(loss)
        for net, now in zip(nets, stored_now, strict=True):  # before the commit
            net.stored.append(now)
            save_checkpoint(lake, run, scenario, e + 1, net.learner, net.stored, net.key)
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
    weights: dict[str, dict[str, np.ndarray]]  # each network's online weights at the round's start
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
    av_fleet: np.ndarray  # int8 [AVs], each AV's fleet code


def train_round(
    profile: Profile,
    lake: Path,
    run: str,
    scenario: str,
    episodes: range,
    nets: list[FleetLearner],
    actors: Actors,
    progress: Progress | None,
) -> list[dict[str, Any] | None]:
    """One round of `train.actors` episodes: played at once by the actors with the round's
    weights, then the learner's updates for them in episode order, the checkpoint, and the
    commits (an episode committed before a kill is played again, checked, not rewritten)."""
    weights = {net.network: _weights(net.learner.online) for net in nets}
    acts = [Act(profile, scenario, e, weights, exploration(profile, e)[1]) for e in episodes]
    played = actors.play(acts)
    for episode in played:  # in episode order
        learn(profile, nets, episode)
    for net in nets:  # before the commits
        save_checkpoint(lake, run, scenario, episodes.stop, net.learner, net.stored, net.key)
    results = []
    for episode in played:
        results.append(commit_played(profile, lake, run, scenario, episode))
        if progress is not None:
            progress(episode.episode, None)
    return results


def _weights(online: QNetwork) -> dict[str, np.ndarray]:
    return {k: v.detach().numpy().copy() for k, v in online.state_dict().items()}


def play_training_episode(job: Act, progress: Progress | None = None) -> Played:
    """An actor's training episode: the AVs act epsilon-greedily with the round's weights (no
    update), from the episode's seed as in the serial protocol; nothing is written."""
    profile, e = job.profile, job.episode
    cfg = profile.dqn
    torch.set_num_threads(cfg.torch_threads)
    networks = {}
    for network, weights in job.weights.items():
        online = q_network(cfg)
        online.load_state_dict({k: torch.tensor(v) for k, v in weights.items()})
        networks[network] = greedy(online, job.epsilon)
    policies = fleet_policies(profile, networks)
    seed = train_seed(profile, e)
    rng = seed_episode(seed)
    wall0 = time.perf_counter()
    sim = RingSim(profile, job.scenario, profile.train.sim_s, controlled=True)
    batches: list[pa.RecordBatch] = []
    seen: list[tuple[np.ndarray, ...]] = []  # (states, possible actions, rewards, actions)
    with sim:
        state = sim.reset(seed)
        agents = sim.agents
        av_fleet = sim.draws.fleet[agents]
        rows = StepRows(sim.draws.cls, e, profile.lake.row_group_rows)
        steps = EpisodeSteps(sim, state, rows, batches.append, True, progress)
        for obs, mask, r in steps:
            chosen = act(policies, av_fleet, obs, mask, rng)  # act
            steps.act(chosen)
            seen.append((obs, mask, r, chosen))
    obs, mask, reward, action = (np.stack(part) for part in zip(*seen, strict=True))
    record = _record(profile, "train", sim, seed, rows, wall0) | {
        "total_reward": float(reward.sum()),
        "epsilon": job.epsilon,
    }
    vehicles = vehicles_table(sim.draws, sim.ids, e)
    return Played(e, batches, vehicles, record, obs, mask, reward, action, av_fleet)


def learn(profile: Profile, nets: list[FleetLearner], played: Played) -> None:
    """The learners' part of an actor's episode: each network's transitions (its fleets' AVs)
    into its buffer step by step, an update of each every `train_every_steps` decisions as the
    serial loop makes them, minibatches from the episode's learner generator (`learner_rng`).
    Sets the record's learning columns and appends the transitions each network stored."""
    cfg, e = profile.dqn, played.episode
    warm, _, lr = exploration(profile, e)
    for net in nets:
        net.learner.set_learning_rate(lr)
    rng = learner_rng(train_seed(profile, e))
    wall0 = time.perf_counter()
    obs, mask, reward, action = played.obs, played.mask, played.reward, played.action
    mine = [net.rows(profile, played.av_fleet) for net in nets]
    losses: list[float] = []
    for d in range(len(obs)):
        if d > 0:  # store (s_{t-1}, a_{t-1}, r_t, s_t)
            for net, m in zip(nets, mine, strict=True):
                a = action[d - 1][m].astype(np.int64)
                net.buffer.add(obs[d - 1][m], a, reward[d][m], obs[d][m], mask[d][m])
        if not warm and (d + 1) % cfg.train_every_steps == 0:
            for net in nets:
                loss = update(net.learner, net.buffer, cfg, rng)  # update
                if loss is not None:
                    losses.append(loss)
    played.record |= {
        "mean_loss": float(np.mean(losses)) if losses else None,
        "learning_rate": None if warm else lr,
        "wall_s": played.record["wall_s"] + time.perf_counter() - wall0,
    }
    for net, m in zip(nets, mine, strict=True):
        net.stored.append((len(obs) - 1) * len(m) if len(obs) else 0)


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


def refill_buffers(
    profile: Profile, lake: Path, run: str, scenario: str, nets: list[FleetLearner]
) -> None:
    """Put back into each network's buffer the transitions it held after the committed training
    episodes, each at its place in the ring, by re-simulating the newest episodes with their
    recorded actions (their states are the live loop's, bit for bit; the steps hashes prove it)."""
    firsts = []  # per network, the oldest episode with a transition still in its buffer
    for net in nets:
        capacity, stored = net.buffer.capacity, net.stored
        first = len(stored)
        while first > 0 and sum(stored[first:]) < capacity:
            first -= 1
        net.buffer._next = sum(stored[:first]) % capacity
        firsts.append(first)
    for e in range(min(firsts), len(nets[0].stored)):
        fill = [net for net, first in zip(nets, firsts, strict=True) if first <= e]
        resimulated, recorded = resimulate_training_episode(profile, lake, run, scenario, e, fill)
        if resimulated != recorded:
            raise TrainingError(
                f"train {scenario} episode {e}: re-simulated with its recorded actions, its steps "
                "differ from the lake's; the replay buffer cannot be rebuilt"
            )
    for net in nets:
        capacity, total = net.buffer.capacity, sum(net.stored)
        if net.buffer._next != total % capacity:
            raise TrainingError(f"train {scenario}: the rebuilt buffer does not end where it did")
        net.buffer.size = min(total, capacity)


def resimulate_training_episode(
    profile: Profile,
    lake: Path,
    run: str,
    scenario: str,
    episode: int,
    fill: Sequence[FleetLearner] = (),
) -> tuple[str, str]:
    """Re-simulate a committed training episode with its recorded actions, storing its
    transitions in the buffers of the networks `fill`; (steps hash re-simulated, recorded)."""
    seed = train_seed(profile, episode)
    sim = RingSim(profile, scenario, profile.train.sim_s, controlled=True)
    hasher = StepsHasher()
    with sim:
        state = sim.reset(seed)
        agents = sim.agents
        mine = [net.rows(profile, sim.draws.fleet[agents]) for net in fill]
        actions, recorded = recorded_actions(lake, run, "train", scenario, episode, sim.draws.n)
        rows = StepRows(sim.draws.cls, episode, profile.lake.row_group_rows)
        prev_obs = prev_action = None
        first_k = sim.k  # the step of the first recorded state: row 0 of `actions`
        steps = EpisodeSteps(sim, state, rows, hasher.update)
        for obs, mask, r in steps:
            if prev_obs is not None:
                for net, m in zip(fill, mine, strict=True):
                    net.buffer.add(prev_obs[m], prev_action[m], r[m], obs[m], mask[m])
            chosen = actions[sim.k - first_k][agents]
            steps.act(chosen)
            prev_obs, prev_action = obs, chosen.astype(np.int64)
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
    policies, name = None, None
    if phase in COMPARATORS:
        policies = (COMPARATORS[phase],)
    if phase == "eval":
        networks, names = {}, []
        for network in profile.networks():
            key = fleet_key(profile, network)
            learner = Learner.new(profile.dqn, network_seed(profile, scenario, key))
            names.append(
                final_checkpoint(lake, run, scenario, profile.train.episodes, learner, key)
            )
            networks[network] = greedy(learner.online)
        policies, name = fleet_policies(profile, networks), CHECKPOINT_SEP.join(names)
    seed = eval_seed(profile, episode)
    wall0 = time.perf_counter()
    level = profile.lake.compression_level
    with EpisodeWriter(lake, run, phase, scenario, episode, level) as writer:
        sim, rows, total_reward = play_evaluation(
            profile, scenario, episode, seed, policies, writer.write_steps, progress
        )
        record = _record(profile, phase, sim, seed, rows, wall0)
        if policies is not None:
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


# The phases whose AV policy needs no training: the comparators of the trained DQN, which drive
# every AV whatever its fleet.
COMPARATORS: dict[str, Policy] = SCRIPTED
CHECKPOINT_SEP = ","  # between the networks' checkpoints in an eval episode's record


def play_evaluation(
    profile: Profile,
    scenario: str,
    episode: int,
    seed: int,
    policies: Sequence[Policy] | None,
    write: Callable[[pa.RecordBatch], None],
    progress: Progress | None = None,
) -> tuple[RingSim, StepRows, float]:
    """Simulate an evaluation-seed episode: the AVs act from the loading period on by
    `policies` (one for every AV, as the comparators `keep` and `random`, or one per fleet,
    `fleet_policies`: the greedy DQN of each network in `eval`), or not at all (None: the
    baseline twin). Each record batch of steps goes to `write`; (simulation, rows, total AV
    reward)."""
    cfg = profile.dqn
    torch.set_num_threads(cfg.torch_threads)
    rng = seed_episode(seed)
    sim = RingSim(profile, scenario, profile.sim.sim_s, controlled=policies is not None)
    with sim:
        state = sim.reset(seed)
        agents = sim.agents
        av_fleet = sim.draws.fleet[agents]
        rows = StepRows(sim.draws.cls, episode, profile.lake.row_group_rows)
        total_reward = 0.0
        decides = policies is not None
        steps = EpisodeSteps(sim, state, rows, write, decides, progress)
        for obs, mask, r in steps:
            total_reward += float(r.sum())
            steps.act(act(policies, av_fleet, obs, mask, rng))  # act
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
