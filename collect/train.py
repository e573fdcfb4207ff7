"""The built-in agents' one loop, and everything that runs it: training, re-simulation for a
resume, evaluation, the comparators and the baseline.

`run_loop` is the paper's algorithm in the order of CleanRL's `dqn.py`: for every control step
of K environments stepped together (`collect.vector`), each AV acts (epsilon-greedy with the
shared network, or by a scripted policy), the environments step, each network stores its AVs'
transitions (s_t, a_t, r_{t+1}, s_{t+1}) in its replay buffer, and every `train_every_steps`
steps it learns (one TD update per learning environment) and, every `target_sync_updates`
updates, syncs its target network. Training, the re-simulation that refills a buffer on resume,
evaluation, the comparators and the baseline are that loop with other policies and learners:

| job | environments | policy | learners |
| --- | --- | --- | --- |
| training (`train_scenario`) | `train.actors` = K, recorded | epsilon-greedy | store and learn |
| refill on resume (`refill_buffers`) | the same K, hashed | the recorded actions | store only |
| evaluation (`evaluation_episode`) | 1, recorded | greedy (the final checkpoints) | none |
| `keep`, `random`, `seek` | 1, recorded | scripted (`collect.fleets`) | none |
| `baseline` | 1, recorded | none: no AV acts | none |

K = 1 is the paper's serial protocol: one episode, its AVs acting with the network as it
learns. With K > 1 a round is K training episodes played in lock step, each with its own seed
and exploration rate, the network learning from all of them as it goes (K updates per learning
step, the serial replay ratio). The first `warmup_episodes` act at random and make no updates.
One seeding block per episode (`seed_episode`): SUMO and the vehicle draws from the episode's
seed in `reset`, exploration from its generator; the minibatches from the learner's generator
of the round's first episode (`learner_rng`).

Resume equals uninterrupted. After each round the learner's small state (networks, optimiser,
update count, transitions stored per episode) is checkpointed BEFORE the round's episodes are
committed, the latest two kept; a committed episode is never rewritten. A training that died
resumes at the first round not wholly committed, from the checkpoint written before it, and
refills each replay buffer from the lake: the committed rounds whose transitions the buffer
still held are re-simulated with their recorded actions in lock step as they ran (SUMO is
deterministic given the seed and the commands), which gives bit for bit the transitions the
live loop stored, in its order, and each re-simulation is checked against its episode's
`steps_sha256`. A round cut short is played again; its committed episodes must hash the same
and are not rewritten.

Fleets (`collect.fleets`): each network (a dqn fleet's own, or the one its fleets share) has
its own learner, buffer and checkpoints, learns from its fleets' AVs only, and is updated at
the same steps as the others, in declaration order, from the same generator.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from collect.checkpoint import (
    CheckpointDamaged,
    checkpoints,
    final_checkpoint,
    load_checkpoint,
    load_named_checkpoint,
    read_checkpoint,
    remove_checkpoints_after,
    save_checkpoint,
)
from collect.dqn import Learner, epsilon, learning_rate, sync_due, sync_target, update
from collect.env import Observation, Progress
from collect.events import TrainingEvents
from collect.fleets import (
    FleetLearner,
    Policy,
    act,
    fleet_key,
    fleet_policies,
    greedy,
    new_learners,
    scripted,
)
from collect.profile import Dqn, Profile
from collect.seeds import eval_seed, learner_rng, network_seed, seed_episode, train_seed
from collect.vector import Envs, open_envs
from lake import read
from lake.layout import checkpoint_path
from lake.schema import COMPARATOR_PHASES
from lake.writer import is_committed

CHECKPOINT_SEP = ","  # between the networks' checkpoints in an eval episode's record


class TrainingError(RuntimeError):
    """A training that cannot resume: its replay buffer cannot be rebuilt from the lake."""


def run_loop(
    envs: Envs,
    seeds: list[int],
    episodes: list[int],
    policies: list[Sequence[Policy]],
    nets: Sequence[FleetLearner] = (),
    cfg: Dqn | None = None,
    learning: int = 0,
    record: bool = True,
    events: TrainingEvents | None = None,
) -> tuple[list[list[int]], list[float]]:
    """One episode in each of len(seeds) environments, stepped together: env k's AVs act by
    `policies[k]` (one per fleet, or one for every AV), each network in `nets` stores its AVs'
    transitions and, with `learning` > 0, makes `learning` TD updates (`cfg`, the profile's
    `[dqn]`) every `train_every_steps` steps (each reported to `events`, if given). Returns the
    transitions each network stored per environment, and the TD losses."""
    rngs = [seed_episode(seed) for seed in seeds]  # the seeding block, one per episode
    minibatches = learner_rng(seeds[0])
    obs = envs.reset(seeds, episodes, record)
    stored = [[0] * len(seeds) for _ in nets]
    losses: list[float] = []
    steps = 0
    while not obs[0].truncated:
        actions = [act(p, o, rng) for p, o, rng in zip(policies, obs, rngs, strict=True)]  # act
        nxt = envs.step(actions)  # step
        for j, net in enumerate(nets):  # store
            for k, (o, a, n) in enumerate(zip(obs, actions, nxt, strict=True)):
                stored[j][k] += net.store(o, a, n)
        steps += 1
        if learning and steps % cfg.train_every_steps == 0:
            for _ in range(learning):
                for net in nets:
                    stats = [] if events is not None else None
                    loss = update(net.learner, net.buffer, cfg, minibatches, stats)  # learn
                    if loss is None:
                        continue
                    losses.append(loss)
                    if events is not None:
                        events.update(net, loss, *stats[0])
                    if sync_due(net.learner, cfg):
                        sync_target(net.learner)  # sync
        obs = nxt
    return stored, losses


def exploration(profile: Profile, episode: int) -> tuple[bool, float, float]:
    """(warm-up, epsilon, learning rate) of a training episode: the schedules."""
    cfg = profile.dqn
    warm = episode < profile.train.warmup_episodes
    decay = cfg.epsilon_decay_episodes
    eps = 1.0 if warm else epsilon(episode, cfg.epsilon_start, cfg.epsilon_end, decay)
    lr = learning_rate(episode, cfg.learning_rate, cfg.lr_decay, cfg.lr_decay_every_episodes)
    return warm, eps, lr


def train_scenario(
    profile: Profile,
    lake: Path,
    run: str,
    scenario: str,
    progress: Progress | None = None,
    envs_on: str = "process",
    progress_queue: Any = None,
) -> list[dict[str, Any] | None]:
    """Train (or resume training) one scenario in rounds of `train.actors` episodes; one result
    per episode, None where committed. With K > 1 actors, their environments live in processes
    of this machine (`envs_on` "process") or in Ray actors ("ray"). With `train.tensorboard`,
    TensorBoard event files beside the run (`collect.events`)."""
    n, k = profile.train.episodes, profile.train.actors
    torch.set_num_threads(profile.dqn.torch_threads)
    nets = new_learners(profile, scenario)  # one per network of the fleets
    start = 0
    while start < n and is_committed(lake, run, "train", scenario, start):
        start += 1
    if start < n:
        start -= start % k  # a round is the unit of resume: one cut short is played again
    start = sound_start(lake, run, scenario, start, [net.key for net in nets])
    if start == n:
        return [None] * n
    results: list[dict[str, Any] | None] = [None] * start
    envs = open_envs(profile, scenario, "train", lake, run, k, envs_on, progress, progress_queue)
    with envs:
        if start > 0:  # resume: the learners after `start` episodes, their buffers from the lake
            for net in nets:
                net.stored = load_checkpoint(lake, run, scenario, start, net.learner, net.key)
            refill_buffers(profile, lake, run, scenario, nets, envs)
        for net in nets:  # written, but not their round
            remove_checkpoints_after(lake, run, scenario, start, net.key)
        events = (
            TrainingEvents(lake, run, scenario, nets, start) if profile.train.tensorboard else None
        )
        try:
            for first in range(start, n, k):
                episodes = list(range(first, min(first + k, n)))
                results += train_round(profile, lake, run, scenario, episodes, nets, envs, events)
                for e in episodes if progress is not None else ():
                    progress(e, None)
        finally:
            if events is not None:
                events.close()
    return results


def sound_start(lake: Path, run: str, scenario: str, start: int, keys: list) -> int:
    """The latest number of trained episodes, at most `start`, from which the training can
    resume: every network's checkpoint there is sound (0 needs none). A damaged or missing
    checkpoint is one line on stderr; the rounds after the older one are played again (their
    committed episodes must hash as the lake's) and rewrite it."""
    older = {t for t, _ in checkpoints(lake, run, scenario, keys[0]) if t < start}
    for t in sorted(older | {start}, reverse=True):
        if t == 0:
            return 0
        problems = []
        for key in keys:
            path = checkpoint_path(lake, run, scenario, t, key)
            try:
                read_checkpoint(path)
            except FileNotFoundError:
                problems.append(f"checkpoint {path.name} of {scenario} is missing")
            except CheckpointDamaged as e:
                problems.append(str(e))
        if not problems:
            return t
        print(
            f"note: train {scenario}: {'; '.join(problems)}; resuming from an older checkpoint: "
            "the committed episodes after it are played again, checked against the lake",
            file=sys.stderr,
            flush=True,
        )
    return 0


def train_round(
    profile: Profile,
    lake: Path,
    run: str,
    scenario: str,
    episodes: list[int],
    nets: list[FleetLearner],
    envs: Envs,
    events: TrainingEvents | None = None,
) -> list[dict[str, Any] | None]:
    """One round: its episodes played and learnt from (`run_loop`), then each network's
    checkpoint, then the commits (then, with `events`, the round's TensorBoard events)."""
    schedules = [exploration(profile, e) for e in episodes]
    lr = schedules[0][2]  # the round's updates run at its first episode's learning rate
    for net in nets:
        net.learner.set_learning_rate(lr)
    policies = [
        fleet_policies(profile, {net.network: greedy(net.learner.online, eps) for net in nets})
        for _, eps, _ in schedules
    ]
    learning = sum(not warm for warm, _, _ in schedules)  # updates per learning step
    seeds = [train_seed(profile, e) for e in episodes]
    stored, losses = run_loop(
        envs, seeds, episodes, policies, nets, profile.dqn, learning, events=events
    )
    for net, counts in zip(nets, stored, strict=True):  # before the commits
        net.stored += counts
        save_checkpoint(lake, run, scenario, episodes[-1] + 1, net.learner, net.stored, net.key)
    mean_loss = float(np.mean(losses)) if losses else None
    extras = [
        {"mean_loss": mean_loss, "epsilon": eps, "learning_rate": None if warm else lr}
        for warm, eps, _ in schedules
    ]
    results = envs.finish(extras)
    if events is not None:  # read back from the lake: the events are a view of its records
        events.round_done(episodes)
    return results


def refill_buffers(
    profile: Profile,
    lake: Path,
    run: str,
    scenario: str,
    nets: list[FleetLearner],
    envs: Envs,
) -> None:
    """Put back into each network's buffer the transitions it held after the committed training
    rounds, each at its place in the ring buffer, by re-simulating the newest rounds with their
    recorded actions in lock step (their transitions are the live loop's, bit for bit, in its
    order; the steps hashes prove it)."""
    k, trained = envs.size, len(nets[0].stored)
    first = trained
    for net in nets:  # the oldest episode with a transition still in some buffer
        capacity, stored = net.buffer.capacity, net.stored
        mine = len(stored)
        while mine > 0 and sum(stored[mine:]) < capacity:
            mine -= 1
        first = min(first, mine)
    first -= first % k  # whole rounds, as they ran
    for net in nets:
        net.buffer._next = sum(net.stored[:first]) % net.buffer.capacity
    for start in range(first, trained, k):
        episodes = list(range(start, min(start + k, trained)))
        seeds = [train_seed(profile, e) for e in episodes]
        policies = [(recorded(lake, run, "train", scenario, e, profile),) for e in episodes]
        run_loop(envs, seeds, episodes, policies, nets, record=False)
        for e, digest in zip(episodes, envs.finish([{}] * len(episodes)), strict=True):
            if digest != read.record(lake, run, "train", scenario, e)["steps_sha256"]:
                raise TrainingError(
                    f"train {scenario} episode {e}: re-simulated with its recorded actions, its "
                    "steps differ from the lake's; the replay buffer cannot be rebuilt"
                )
    for net in nets:
        capacity, total = net.buffer.capacity, sum(net.stored)
        if net.buffer._next != total % capacity:
            raise TrainingError(f"train {scenario}: the rebuilt buffer does not end where it did")
        net.buffer.size = min(total, capacity)


def recorded(
    lake: Path, run: str, phase: str, scenario: str, episode: int, profile: Profile
) -> Policy:
    """The policy that replays a committed episode's recorded actions (the row of step t holds
    the action chosen at t)."""
    n_vehicles = read.record(lake, run, phase, scenario, episode)["n_vehicles"]
    actions = read.actions(lake, run, phase, scenario, episode, n_vehicles)
    step_s = profile.sim.step_s

    def replay(obs: Observation, rows: Any, rng: np.random.Generator) -> np.ndarray:
        return actions[round(obs.t / step_s) - 1][obs.veh][rows]

    return replay


def resimulate_training_episode(
    profile: Profile, lake: Path, run: str, scenario: str, episode: int
) -> tuple[str, str]:
    """Re-simulate a committed training episode alone with its recorded actions; (steps hash
    re-simulated, recorded). The learner's part is not in it: the transitions it stores depend
    on nothing but the actions, and the actions are the lake's."""
    seed = train_seed(profile, episode)
    policy = recorded(lake, run, "train", scenario, episode, profile)
    with open_envs(profile, scenario, "train", lake, run) as envs:
        run_loop(envs, [seed], [episode], [(policy,)], record=False)
        (digest,) = envs.finish([{}])
    return digest, read.record(lake, run, "train", scenario, episode)["steps_sha256"]


def record_comparator_twins(
    profile: Profile, lake: Path, run: str, phase: str, scenario: str, episode: int, seed: int
) -> None:
    """One comparator episode (`keep`, `random` or `seek`) of `episode`'s number and `seed`,
    played by the loop as `collect run` plays it: the twin `RingEnv(twins=...)` records beside
    each evaluation episode of an outside agent."""
    policies, extras = phase_policies(profile, lake, run, phase, scenario)
    with open_envs(profile, scenario, phase, lake, run) as envs:
        run_loop(envs, [seed], [episode], [policies])
        envs.finish([extras])


def phase_policies(
    profile: Profile,
    lake: Path,
    run: str,
    phase: str,
    scenario: str,
    checkpoints: str | None = None,
) -> tuple[tuple[Policy, ...], dict[str, Any]]:
    """The policies of a baseline, evaluation or comparator episode, and the record columns
    that say so: `eval` drives by each network's final checkpoint, greedily (or those named in
    `checkpoints`, as an evaluation record names them); the comparators by their scripted
    policy; the baseline by none (its AVs never act)."""
    if phase in COMPARATOR_PHASES:
        return (scripted(profile)[phase],), {}
    if phase != "eval":
        return (), {}
    networks, names = {}, []
    named = checkpoints.split(CHECKPOINT_SEP) if checkpoints else [None] * len(profile.networks())
    for network, name in zip(profile.networks(), named, strict=True):
        key = fleet_key(profile, network)
        learner = Learner.new(profile.dqn, profile.control.state_size,
                              network_seed(profile, scenario, key))  # fmt: skip
        if name is None:
            name = final_checkpoint(lake, run, scenario, profile.train.episodes, learner, key)
        else:
            load_named_checkpoint(lake, name, learner)
        names.append(name)
        networks[network] = greedy(learner.online)
    extras = {"epsilon": 0.0, "checkpoint": CHECKPOINT_SEP.join(names)}
    return fleet_policies(profile, networks), extras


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
    episode with its evaluation seed; None if it is already committed."""
    if is_committed(lake, run, phase, scenario, episode):
        return None
    torch.set_num_threads(profile.dqn.torch_threads)
    policies, extras = phase_policies(profile, lake, run, phase, scenario)
    seed = eval_seed(profile, episode)
    with open_envs(profile, scenario, phase, lake, run, progress=progress) as envs:
        run_loop(envs, [seed], [episode], [policies])
        (result,) = envs.finish([extras])
    if progress is not None:
        progress(episode, None)
    return result


def hash_episode(
    profile: Profile, lake: Path, run: str, phase: str, scenario: str, episode: int,
    seed: int, policies: Sequence[Policy],
) -> str:  # fmt: skip
    """The steps hash of an episode played again with `policies`, nothing written."""
    with open_envs(profile, scenario, phase, lake, run) as envs:
        run_loop(envs, [seed], [episode], [policies], record=False)
        (digest,) = envs.finish([{}])
    return digest
