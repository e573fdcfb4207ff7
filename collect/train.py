"""Training and evaluation runs of the shared DQN, with checkpoints under `<lake>/checkpoints/`.

Training a scenario is one job: episodes with the training seeds, the first `warmup_episodes`
with random actions and no updates (their transitions fill the buffer), then epsilon-greedy
with updates. A checkpoint (networks, optimiser, schedule position, update count, random
states) is written every `checkpoint_every` episodes and at the end; a training that died
resumes from its last checkpoint, and the training episodes committed after that checkpoint are
withdrawn and redone, so the lake always matches the policy that produced it. The replay buffer
is not checkpointed (it would be most of a checkpoint's size): a resumed training refills it.

Evaluation episodes run the final checkpoint greedily, each with its evaluation seed (the same
as its baseline twin's), and name that checkpoint in their episodes record.
"""

from __future__ import annotations

import os
import re
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from collect.dqn import DqnController, Learner, epsilon, learning_rate
from collect.episode import collect_episode
from collect.profile import Profile
from collect.scenario import Draws, eval_seed, train_seed
from lake.writer import is_committed, retract_episode

_CHECKPOINT = re.compile(r"^episode-(\d{5})\.pt$")
KEEP_CHECKPOINTS = 2  # the latest two: the newest may be the one an interrupted write left


class TrainingError(RuntimeError):
    """A training or evaluation that cannot go on (e.g. evaluation without a trained policy)."""


def checkpoint_dir(lake: Path, run: str, scenario: str) -> Path:
    return Path(lake) / "checkpoints" / f"run={run}" / f"scenario={scenario}"


def checkpoints(lake: Path, run: str, scenario: str) -> list[tuple[int, Path]]:
    """(episodes trained, path) of every checkpoint of a scenario, oldest first."""
    folder = checkpoint_dir(lake, run, scenario)
    found = [(int(m[1]), p) for p in folder.glob("*.pt") if (m := _CHECKPOINT.match(p.name))]
    return sorted(found)


def network_seed(profile: Profile, scenario: str) -> int:
    """The seed of a scenario's network initialisation (one network per scenario)."""
    return (profile.seed + zlib.crc32(scenario.encode())) % 2**31


def save_checkpoint(lake: Path, run: str, scenario: str, learner: Learner, trained: int) -> Path:
    """Write the checkpoint after `trained` episodes, atomically; prune the older ones."""
    folder = checkpoint_dir(lake, run, scenario)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"episode-{trained:05d}.pt"
    temp = path.with_name(path.name + ".inprogress")
    torch.save(
        {"learner": learner.state_dict(), "trained": trained, "torch_rng": torch.get_rng_state()},
        temp,
    )
    with open(temp, "rb") as f:
        os.fsync(f.fileno())
    os.replace(temp, path)
    for _, old in checkpoints(lake, run, scenario)[:-KEEP_CHECKPOINTS]:
        old.unlink()
    return path


def load_checkpoint(path: Path, learner: Learner) -> int:
    """Restore `learner` (and torch's random state) from `path`; returns the episodes trained."""
    state = torch.load(path, weights_only=False)
    learner.load_state_dict(state["learner"])
    torch.set_rng_state(state["torch_rng"])
    return state["trained"]


def _learning_columns(controller: DqnController, lr: float | None) -> dict[str, Any]:
    losses = controller.losses
    return {
        "total_reward": controller.total_reward,
        "mean_loss": float(np.mean(losses)) if losses else None,
        "epsilon": controller.eps,
        "learning_rate": lr,
    }


def train_scenario(
    profile: Profile,
    lake: Path,
    run: str,
    scenario: str,
    progress: Callable[[int, float | None], None] | None = None,
) -> list[dict[str, Any] | None]:
    """Train (or resume training) one scenario; one result per episode, None where skipped."""
    cfg, n = profile.dqn, profile.train.episodes
    torch.set_num_threads(cfg.torch_threads)
    learner = Learner(cfg, network_seed(profile, scenario))
    saved = checkpoints(lake, run, scenario)
    start = load_checkpoint(saved[-1][1], learner) if saved else 0
    if start == n and all(is_committed(lake, run, "train", scenario, e) for e in range(n)):
        return [None] * n
    for e in range(start, n):  # episodes the checkpoint does not know of are redone
        retract_episode(lake, run, "train", scenario, e)
    results: list[dict[str, Any] | None] = [None] * start
    for e in range(start, n):
        warm = e < profile.train.warmup_episodes
        eps = (
            1.0
            if warm
            else epsilon(e, cfg.epsilon_start, cfg.epsilon_end, cfg.epsilon_decay_episodes)
        )
        lr = learning_rate(e, cfg.learning_rate, cfg.lr_decay)
        learner.set_learning_rate(lr)
        seed = train_seed(profile, e)
        rng = np.random.default_rng(seed)  # exploration and minibatches of this episode

        def make(draws: Draws, eps: float = eps, rng: np.random.Generator = rng, warm: bool = warm):
            return DqnController(
                learner, draws.cls, profile.ring.lanes, profile.ring.length_m, eps, rng,
                store=True, update=not warm,
            )  # fmt: skip

        results.append(
            collect_episode(
                profile,
                lake,
                run,
                "train",
                scenario,
                e,
                seed,
                controller=make,
                progress=None if progress is None else (lambda t, e=e: progress(e, t)),
                finish=lambda c, lr=lr, warm=warm: _learning_columns(c, None if warm else lr),
            )  # fmt: skip
        )
        if progress is not None:
            progress(e, None)
        if (e + 1) % profile.train.checkpoint_every == 0 or e + 1 == n:
            save_checkpoint(lake, run, scenario, learner, e + 1)
    return results


def final_checkpoint(profile: Profile, lake: Path, run: str, scenario: str) -> Path:
    saved = checkpoints(lake, run, scenario)
    if not saved or saved[-1][0] != profile.train.episodes:
        done = saved[-1][0] if saved else 0
        raise TrainingError(
            f"{scenario}: evaluation needs the trained policy ({done} of "
            f"{profile.train.episodes} training episodes done); run phase train first"
        )
    return saved[-1][1]


def greedy_controller(
    profile: Profile, scenario: str, checkpoint: Path, seed: int
) -> Callable[[Draws], DqnController]:
    """The evaluation controller of an episode: the checkpoint's network, greedy, not learning."""
    torch.set_num_threads(profile.dqn.torch_threads)
    learner = Learner(profile.dqn, network_seed(profile, scenario))
    load_checkpoint(checkpoint, learner)
    rng = np.random.default_rng(seed)

    def make(draws: Draws) -> DqnController:
        return DqnController(
            learner, draws.cls, profile.ring.lanes, profile.ring.length_m, 0.0, rng,
            store=False, update=False,
        )  # fmt: skip

    return make


def evaluate_episode(
    profile: Profile,
    lake: Path,
    run: str,
    scenario: str,
    episode: int,
    progress: Callable[[float], None] | None = None,
) -> dict[str, Any] | None:
    """One greedy evaluation episode with the final checkpoint; None if already committed."""
    if is_committed(lake, run, "eval", scenario, episode):
        return None
    path = final_checkpoint(profile, lake, run, scenario)
    seed = eval_seed(profile, episode)
    name = path.relative_to(lake).as_posix()
    return collect_episode(
        profile, lake, run, "eval", scenario, episode, seed,
        controller=greedy_controller(profile, scenario, path, seed), progress=progress,
        finish=lambda c: _learning_columns(c, None) | {"checkpoint": name},
    )  # fmt: skip
