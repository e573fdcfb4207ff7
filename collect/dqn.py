"""The self-interested DQN's learner: one network shared by every AV, each AV rewarded by its own
speed. Pure functions and plain containers; the loop that joins them with the environment is
`collect.train`, the decision problem (states, rewards, possible actions) is `collect.mdp`.

Read top to bottom: the network, epsilon-greedy action choice, the replay buffer, the epsilon
and learning-rate schedules, the TD update, and the learner (networks and optimiser) with its
checkpoint form, its update and its target sync. No system-level objective and no coordination:
each AV's transition is its own (s, a, r, s'), and all AVs share the network and the buffer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

from collect.mdp import random_valid
from collect.profile import Dqn
from collect.sim import N_ACTIONS


class QNetwork(nn.Module):
    """Fully connected state_size - hidden... - 3, ReLU between layers. `dueling`: the last
    hidden layer feeds a state value V and advantages A, Q = V + A - mean(A) (Wang et al. 2016),
    which learns the small differences between actions apart from the large value of a state."""

    def __init__(self, state_size: int, hidden: tuple[int, ...], dueling: bool = False) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        width = state_size
        for h in hidden:
            layers += [nn.Linear(width, h), nn.ReLU()]
            width = h
        self.dueling = dueling
        if dueling:
            self.net = nn.Sequential(*layers)
            self.value = nn.Linear(width, 1)
            self.advantage = nn.Linear(width, N_ACTIONS)
        else:
            layers.append(nn.Linear(width, N_ACTIONS))
            self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.dueling:
            return self.net(x)
        h = self.net(x)
        a = self.advantage(h)
        return self.value(h) + a - a.mean(dim=1, keepdim=True)


def q_network(cfg: Dqn, state_size: int) -> QNetwork:
    """The profile's network for states of `state_size` values (`control.state_size`),
    untrained."""
    return QNetwork(state_size, cfg.hidden, cfg.dueling)


def masked_argmax(q: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    return q.masked_fill(~mask, -torch.inf).argmax(dim=1)


def masked_max(q: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    return q.masked_fill(~mask, -torch.inf).max(dim=1).values


def epsilon_greedy(
    online: QNetwork, states: np.ndarray, mask: np.ndarray, eps: float, rng: np.random.Generator
) -> np.ndarray:
    """One action per row of `states` (int8): with probability `eps` a uniformly random possible
    action, else the network's best possible one. Draws from `rng` whatever `eps` is."""
    explore = rng.random(len(states)) < eps
    random_action = random_valid(mask, rng)
    with torch.no_grad():
        greedy = masked_argmax(online(torch.from_numpy(states)), torch.from_numpy(mask))
    return np.where(explore, random_action, greedy.numpy()).astype(np.int8)


@dataclass
class ReplayBuffer:
    """A ring buffer of transitions (s, a, r, s', mask of s'), shared by all AVs."""

    capacity: int
    state_size: int
    size: int = 0
    _next: int = 0
    s: np.ndarray = field(init=False)
    a: np.ndarray = field(init=False)
    r: np.ndarray = field(init=False)
    s2: np.ndarray = field(init=False)
    mask2: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.s = np.zeros((self.capacity, self.state_size), np.float32)
        self.a = np.zeros(self.capacity, np.int64)
        self.r = np.zeros(self.capacity, np.float32)
        self.s2 = np.zeros((self.capacity, self.state_size), np.float32)
        self.mask2 = np.zeros((self.capacity, N_ACTIONS), bool)

    def add(
        self, s: np.ndarray, a: np.ndarray, r: np.ndarray, s2: np.ndarray, mask2: np.ndarray
    ) -> None:
        for start in range(0, len(a), self.capacity):  # a batch larger than the buffer wraps
            part = slice(start, start + self.capacity)
            n = len(a[part])
            idx = (self._next + np.arange(n)) % self.capacity
            self.s[idx], self.a[idx], self.r[idx] = s[part], a[part], r[part]
            self.s2[idx], self.mask2[idx] = s2[part], mask2[part]
            self._next = (self._next + n) % self.capacity
            self.size = min(self.size + n, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator) -> tuple[torch.Tensor, ...]:
        idx = rng.integers(0, self.size, batch_size)
        return (
            torch.from_numpy(self.s[idx]),
            torch.from_numpy(self.a[idx]),
            torch.from_numpy(self.r[idx]),
            torch.from_numpy(self.s2[idx]),
            torch.from_numpy(self.mask2[idx]),
        )


def epsilon(episode: int, start: float, end: float, decay: float) -> float:
    """The paper's exploration rate: end + (start - end) · exp(-episode / decay)."""
    return end + (start - end) * math.exp(-episode / decay)


def learning_rate(episode: int, initial: float, decay: float, every: int = 1) -> float:
    """Adam's learning rate in `episode`: initial · decay^(episode // every), an exponential
    decay applied once every `every` episodes."""
    return initial * decay ** (episode // every)


def td_update(
    online: QNetwork,
    target: QNetwork,
    optimizer: torch.optim.Optimizer,
    batch: tuple[torch.Tensor, ...],
    gamma: float,
    double: bool = False,
    stats: list[tuple[float, float]] | None = None,
) -> float:
    """One gradient step on the Huber TD loss; returns the loss before the step, and appends
    to `stats` (if given) the minibatch's mean absolute TD error and mean Q(s, a), read from
    the step's own tensors (nothing is computed again, nothing changes).

    Episodes end by a time limit, not a terminal state, so every transition bootstraps.
    `double`: the online network picks the next action and the target network values it
    (van Hasselt et al. 2016), which removes the max's upward bias.
    """
    s, a, r, s2, mask2 = batch
    with torch.no_grad():
        if double:
            best = masked_argmax(online(s2), mask2)
            y = r + gamma * target(s2).gather(1, best[:, None]).squeeze(1)
        else:
            y = r + gamma * masked_max(target(s2), mask2)
    q = online(s).gather(1, a[:, None]).squeeze(1)
    loss = nn.functional.smooth_l1_loss(q, y)
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    if stats is not None:
        q = q.detach()
        stats.append(((y - q).abs().mean().item(), q.mean().item()))
    return loss.item()


@dataclass
class Learner:
    """The shared network, its target, the optimiser and the count of TD updates made."""

    online: QNetwork
    target: QNetwork
    optimizer: torch.optim.Optimizer
    updates: int = 0

    @classmethod
    def new(cls, cfg: Dqn, state_size: int, seed: int) -> Learner:
        """Fresh networks for states of `state_size` values from `seed` (the target a copy of
        the online network), Adam."""
        torch.manual_seed(seed)
        online, target = q_network(cfg, state_size), q_network(cfg, state_size)
        target.load_state_dict(online.state_dict())
        # the fused Adam: one kernel for all parameters instead of a loop over them (0.24 against
        # 0.66 ms of a 2 ms batch-64 update here, bench.training); deterministic on the CPU
        adam = torch.optim.Adam(online.parameters(), lr=cfg.learning_rate, fused=True)
        return cls(online, target, adam)

    def set_learning_rate(self, lr: float) -> None:
        for group in self.optimizer.param_groups:
            group["lr"] = lr

    def state_dict(self) -> dict:
        return {
            "online": self.online.state_dict(),
            "target": self.target.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "updates": self.updates,
        }

    def load_state_dict(self, state: dict) -> None:
        self.online.load_state_dict(state["online"])
        self.target.load_state_dict(state["target"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.updates = state["updates"]


def update(
    learner: Learner,
    buffer: ReplayBuffer,
    cfg: Dqn,
    rng: np.random.Generator,
    stats: list[tuple[float, float]] | None = None,
) -> float | None:
    """One TD step on a minibatch from `buffer` if it holds one (else None: no update);
    returns the loss (and `td_update`'s `stats`)."""
    if buffer.size < cfg.batch_size:
        return None
    batch = buffer.sample(cfg.batch_size, rng)
    loss = td_update(
        learner.online, learner.target, learner.optimizer, batch, cfg.gamma, cfg.double, stats
    )
    learner.updates += 1
    return loss


def sync_due(learner: Learner, cfg: Dqn) -> bool:
    """Whether the update just made is one after which the target network is synced (every
    `target_sync_updates` updates)."""
    return learner.updates % cfg.target_sync_updates == 0


def sync_target(learner: Learner) -> None:
    """The target network becomes a copy of the online network."""
    learner.target.load_state_dict(learner.online.state_dict())
