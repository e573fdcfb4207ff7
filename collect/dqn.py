"""The self-interested DQN's parts: one network shared by every AV, each AV rewarded by its own
speed. Pure functions and plain containers; the loop that joins them is `collect.train`.

Read top to bottom: the state vector, action masking, the network, epsilon-greedy action choice,
the replay buffer, the epsilon and learning-rate schedules, the TD update, the reward, and the
learner (networks and optimiser) with its checkpoint form. No system-level objective and no
coordination: each AV's transition is its own (s, a, r, s'), and all AVs share the network and
the buffer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

from collect.profile import Dqn
from collect.scenario import AV
from collect.sim import N_ACTIONS, StepState

OWN_FEATURES = 4  # x, y, u, l of the AV itself
NEIGHBOUR_FEATURES = 5  # x, y, u, l, c of each vehicle within the sensing radius


def neighbour_slots(state_size: int) -> int:
    """How many neighbours fit in the state vector after the AV's own features."""
    return (state_size - OWN_FEATURES) // NEIGHBOUR_FEATURES


def build_states(
    s: StepState, agents: np.ndarray, cfg: Dqn, lanes: int, ring_m: float
) -> np.ndarray:
    """One state vector per agent (rows), float32 [len(agents), state_size].

    Layout: the agent's own 4 features, then up to `neighbour_slots` neighbours within
    `sensing_radius_m` (Euclidean, as the paper's circle), nearest first, 5 features each, then
    zeros (padding, also for unused slots). Encodings:
    - "relative" (default): own (x/R, y/R, u/v, l/(lanes-1)) with R the ring radius and v the
      speed scale; each neighbour (signed distance along the ring / radius, lane offset /
      (lanes-1), u/v, l/(lanes-1), c = +1 AV or -1 HV), so a padded slot (all zeros) never looks
      like a vehicle;
    - "absolute" (the paper's literal one): own (x, y, u, l) and neighbours (x, y, u, l, c with
      c = 1 AV, 0 HV), in SI units and lane numbers.
    """
    n_slots = neighbour_slots(cfg.state_size)
    m = len(agents)
    out = np.zeros((m, cfg.state_size), dtype=np.float32)
    if m == 0:
        return out
    if cfg.state_encoding == "lanes":
        return _lane_slots(s, agents, cfg, lanes, ring_m, out)
    x, y = s.x_m, s.y_m
    d2 = np.square(x[agents, None] - x[None, :]) + np.square(y[agents, None] - y[None, :])
    d2[np.arange(m), agents] = np.inf  # an agent is not its own neighbour
    d2[d2 > cfg.sensing_radius_m**2] = np.inf
    k = min(n_slots, d2.shape[1])
    # the k nearest of each row in order of distance, ties by vehicle index (a stable sort of
    # columns in index order: one sort, where a partition and then a lexsort took 2.6 times as
    # long); slots beyond the vehicles in range are zeroed below
    order = np.argsort(d2, axis=1, kind="stable")[:, :k]
    present = np.isfinite(np.take_along_axis(d2, order, axis=1))
    return encode_states(s, agents, order, present, cfg, lanes, ring_m, out)


def encode_states(
    s: StepState,
    agents: np.ndarray,
    order: np.ndarray,
    present: np.ndarray,
    cfg: Dqn,
    lanes: int,
    ring_m: float,
    out: np.ndarray,
) -> np.ndarray:
    """`out` filled with each agent's own features and those of its neighbours `order`
    [agents, k] (vehicle indices, nearest first; zeros where not `present`), in the "relative"
    or "absolute" encoding (`build_states`)."""
    m, k = order.shape
    x, y, u = s.x_m, s.y_m, s.speed_mps
    lane = s.lane.astype(np.float64)
    is_av = s.cls == AV
    top = max(lanes - 1, 1)
    if cfg.state_encoding == "absolute":
        own = np.stack([x[agents], y[agents], u[agents], lane[agents]], axis=1)
        table = np.stack([x, y, u, lane, is_av.astype(np.float64)], axis=1)
        feats = table[order]  # [m, k, 5], one gather
    else:
        radius = ring_m / (2 * math.pi)
        v = cfg.speed_scale_mps
        own = np.stack(
            [x[agents] / radius, y[agents] / radius, u[agents] / v, lane[agents] / top], 1
        )
        table = np.stack([s.pos_m, lane / top, u / v, lane / top, np.where(is_av, 1.0, -1.0)], 1)
        feats = table[order]
        ahead = (feats[:, :, 0] - s.pos_m[agents, None] + ring_m / 2) % ring_m - ring_m / 2
        feats[:, :, 0] = ahead / cfg.sensing_radius_m
        feats[:, :, 1] -= lane[agents, None] / top
    feats[~present] = 0.0
    out[:, :OWN_FEATURES] = own
    out[:, OWN_FEATURES : OWN_FEATURES + k * NEIGHBOUR_FEATURES] = feats.reshape(m, -1)
    return out


def _lane_slots(
    s: StepState, agents: np.ndarray, cfg: Dqn, lanes: int, ring_m: float, out: np.ndarray
) -> np.ndarray:
    """The "lanes" encoding: the same vehicles and features as "relative", in fixed slots. The
    neighbours within the sensing circle fall into buckets by lane offset (-(lanes-1) ..
    lanes-1) and side (ahead, behind); each bucket holds its `k` nearest along the ring, nearest
    first, so the leader in the agent's own lane is always in the same slot."""
    m, n = len(agents), len(s.cls)
    offsets = 2 * lanes - 1
    buckets = 2 * offsets
    k = neighbour_slots(cfg.state_size) // buckets
    x, y, u = s.x_m, s.y_m, s.speed_mps
    lane = s.lane.astype(np.int64)
    d2 = np.square(x[agents, None] - x[None, :]) + np.square(y[agents, None] - y[None, :])
    ahead = (s.pos_m[None, :] - s.pos_m[agents, None] + ring_m / 2) % ring_m - ring_m / 2
    offset = lane[None, :] - lane[agents, None]
    bucket = (offset + lanes - 1) * 2 + (ahead < 0)
    seen = d2 <= cfg.sensing_radius_m**2
    seen[np.arange(m), agents] = False  # an agent is not its own neighbour
    bucket = np.where(seen, bucket, buckets)  # unseen vehicles sort last, in no bucket
    key = bucket * (2 * ring_m) + np.abs(ahead)
    order = np.argsort(key, axis=1, kind="stable")
    sorted_bucket = np.take_along_axis(bucket, order, axis=1)
    counts = (sorted_bucket[:, :, None] == np.arange(buckets)).sum(axis=1)
    starts = np.concatenate([np.zeros((m, 1), np.int64), np.cumsum(counts, axis=1)], axis=1)
    rank = np.arange(n)[None, :] - np.take_along_axis(starts, sorted_bucket, axis=1)
    keep = (sorted_bucket < buckets) & (rank < k)
    rows, cols = np.nonzero(keep)
    j = order[rows, cols]
    slot = sorted_bucket[rows, cols] * k + rank[rows, cols]
    top = max(lanes - 1, 1)
    feats = np.stack(
        [
            ahead[rows, j] / cfg.sensing_radius_m,
            offset[rows, j] / top,
            u[j] / cfg.speed_scale_mps,
            lane[j] / top,
            np.where(s.cls[j] == AV, 1.0, -1.0),
        ],
        axis=1,
    )
    radius = ring_m / (2 * math.pi)
    out[:, 0] = x[agents] / radius
    out[:, 1] = y[agents] / radius
    out[:, 2] = u[agents] / cfg.speed_scale_mps
    out[:, 3] = lane[agents] / top
    base = OWN_FEATURES + slot * NEIGHBOUR_FEATURES
    out[rows[:, None], base[:, None] + np.arange(NEIGHBOUR_FEATURES)] = feats
    return out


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


def q_network(cfg: Dqn) -> QNetwork:
    """The profile's network, untrained."""
    return QNetwork(cfg.state_size, cfg.hidden, cfg.dueling)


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


def random_valid(mask: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A uniformly random possible action per row of `mask`."""
    weights = mask / mask.sum(axis=1, keepdims=True)
    return (rng.random((len(mask), 1)) > np.cumsum(weights, axis=1)).sum(axis=1)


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
) -> float:
    """One gradient step on the Huber TD loss; returns the loss before the step.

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
    return loss.item()


def reward_parts(speed_mps: np.ndarray, lane_change: np.ndarray, cfg: Dqn) -> dict[str, np.ndarray]:
    """The reward's parts, keyed like the profile's weights: w_speed·u and -w_lane_change·I."""
    return {
        "speed": cfg.w_speed * speed_mps,
        "lane_change": -cfg.w_lane_change * (lane_change != 0),
    }


def reward(speed_mps: np.ndarray, lane_change: np.ndarray, cfg: Dqn) -> np.ndarray:
    """r_t = w_speed·u_t - w_lane_change·I_t per AV, I_t = 1 when its lane change completed in
    the step that ended at t (float64)."""
    parts = reward_parts(speed_mps, lane_change, cfg)
    return parts["speed"] + parts["lane_change"]


def observe(
    s: StepState, agents: np.ndarray, cfg: Dqn, lanes: int, ring_m: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What the AVs see at a step: (states float32, possible actions bool, rewards float64).
    The possible actions are the simulation's (`RingSim.possible_actions`)."""
    if s.possible is None:
        raise ValueError(
            f"the state at t = {s.t:g} s carries no possible actions: the AVs do not act"
        )
    states = build_states(s, agents, cfg, lanes, ring_m)
    return states, s.possible, reward(s.speed_mps[agents], s.lane_change[agents], cfg)


@dataclass
class Learner:
    """The shared network, its target, the optimiser and the count of TD updates made."""

    online: QNetwork
    target: QNetwork
    optimizer: torch.optim.Optimizer
    updates: int = 0

    @classmethod
    def new(cls, cfg: Dqn, seed: int) -> Learner:
        """Fresh networks from `seed` (the target a copy of the online network), Adam."""
        torch.manual_seed(seed)
        online, target = q_network(cfg), q_network(cfg)
        target.load_state_dict(online.state_dict())
        return cls(online, target, torch.optim.Adam(online.parameters(), lr=cfg.learning_rate))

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
    learner: Learner, buffer: ReplayBuffer, cfg: Dqn, rng: np.random.Generator
) -> float | None:
    """One TD step on a minibatch from `buffer` if it holds one (else None: no update); the
    target network is synced every `target_sync_updates` updates. Returns the loss."""
    if buffer.size < cfg.batch_size:
        return None
    batch = buffer.sample(cfg.batch_size, rng)
    loss = td_update(
        learner.online, learner.target, learner.optimizer, batch, cfg.gamma, cfg.double
    )
    learner.updates += 1
    if learner.updates % cfg.target_sync_updates == 0:
        learner.target.load_state_dict(learner.online.state_dict())
    return loss
