"""The AVs' fleets in the loops: which policy drives which AV, and one learner per network.

A profile's `[[fleets]]` split each episode's AVs (drawn in `collect.scenario.draw_vehicles`);
without them every AV is in one fleet, today's shared DQN. In `train` and `eval` each fleet
drives by its policy: `dqn` by its network (its own, or the one it shares), `keep`, `random`
and `seek` as the comparators of the same names. A network (`FleetLearner`) is the DQN's
learner with its own replay buffer, fed only by the AVs of the fleets that drive by it, and
checkpointed on its own (`fleet_key`). The loop that uses them is `collect.train`; the DQN's
parts in `collect.dqn` know nothing of fleets. The scripted policies (`keep`, `random`,
`seek`) are here too: a fleet may drive by one, and the comparator phases drive every AV by
one.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from collect.dqn import Learner, QNetwork, ReplayBuffer, epsilon_greedy
from collect.env import Observation
from collect.mdp import lane_prospects, random_valid, seek_lanes
from collect.profile import Profile
from collect.seeds import network_seed
from collect.sim import ACTION_KEEP

# An AV policy: (observation, the AV rows it drives: all of them or a fleet's, the episode's
# generator) -> one action per row (int8).
Rows = np.ndarray | slice
Policy = Callable[[Observation, Rows, np.random.Generator], np.ndarray]
ALL = slice(None)  # the rows of every AV


def keep_lane(obs: Observation, rows: Rows, rng: np.random.Generator) -> np.ndarray:
    """`keep`: no AV ever asks for a lane change (action 0 every step)."""
    return np.full(len(obs.mask[rows]), ACTION_KEEP, np.int8)


def uniform_random(obs: Observation, rows: Rows, rng: np.random.Generator) -> np.ndarray:
    """`random`: a uniformly random possible action per AV, from the episode's generator."""
    return random_valid(obs.mask[rows], rng).astype(np.int8)


def lane_seeker(profile: Profile) -> Policy:
    """`seek`: each AV asks for the possible adjacent lane whose nearest vehicle ahead (within
    `control.sensing_radius_m`) is faster than its own lane's by more than
    `control.seek_gain_mps`, a free lane beating any (`collect.mdp.seek_lanes`)."""
    control, ring = profile.control, profile.ring

    def act(obs: Observation, rows: Rows, rng: np.random.Generator) -> np.ndarray:
        prospects = lane_prospects(
            obs.ring, obs.veh[rows], ring.lanes, ring.length_m, control.sensing_radius_m
        )
        return seek_lanes(prospects, obs.mask[rows], control.seek_gain_mps)

    return act


def scripted(profile: Profile) -> dict[str, Policy]:
    """The policies that need no network: the comparator phases, and fleets of these policies."""
    return {"keep": keep_lane, "random": uniform_random, "seek": lane_seeker(profile)}


def greedy(online: QNetwork, eps: float = 0.0) -> Policy:
    """A network's policy: epsilon-greedy with `eps` (0: the trained DQN of `eval`); it acts
    with the network as it is at each call, so a learner's updates show at once."""

    def act(obs: Observation, rows: Rows, rng: np.random.Generator) -> np.ndarray:
        return epsilon_greedy(online, obs.states[rows], obs.mask[rows], eps, rng)

    return act


def fleet_policies(profile: Profile, networks: dict[str, Policy]) -> tuple[Policy, ...]:
    """One policy per fleet (`Profile.av_fleets` order): a dqn fleet's network's from
    `networks` (by owner), the others' scripted."""
    by_name = scripted(profile)
    return tuple(
        networks[f.network] if f.network else by_name[f.policy] for f in profile.av_fleets()
    )


def act(policies: Sequence[Policy], obs: Observation, rng: np.random.Generator) -> np.ndarray:
    """Each AV's action (int8) by its fleet's policy; one policy drives every AV. Fleets draw
    from `rng` in declaration order."""
    if len(policies) == 1:
        return policies[0](obs, ALL, rng)
    chosen = np.full(len(obs.mask), ACTION_KEEP, np.int8)
    for k, policy in enumerate(policies):
        rows = np.flatnonzero(obs.fleet == k)
        if len(rows):
            chosen[rows] = policy(obs, rows, rng)
    return chosen


def fleet_key(profile: Profile, network: str) -> str | None:
    """A network's level in checkpoint paths and network seeds: its fleet's name, or None for
    the one fleet of a profile without fleets (the paths and seeds from before fleets)."""
    return network if profile.fleets else None


@dataclass
class FleetLearner:
    """One network of a scenario's training: the learner, its replay buffer, and the transitions
    each training episode stored in it (what a resume needs to rebuild the buffer)."""

    network: str  # the fleet that owns it
    key: str | None  # `fleet_key`
    learner: Learner
    buffer: ReplayBuffer
    stored: list[int] = field(default_factory=list)
    fleets: tuple[int, ...] = ()  # the codes of the fleets that drive by it
    every_fleet: bool = True  # it learns from every AV (no other network)

    def store(self, obs: Observation, action: np.ndarray, nxt: Observation) -> int:
        """Put its fleets' AVs' transitions (s, a, r, s', possible actions of s') into the
        buffer; how many."""
        mine = ALL if self.every_fleet else np.flatnonzero(np.isin(obs.fleet, self.fleets))
        a = action[mine].astype(np.int64)
        self.buffer.add(obs.states[mine], a, nxt.reward[mine], nxt.states[mine], nxt.mask[mine])
        return len(a)


def new_learners(profile: Profile, scenario: str) -> list[FleetLearner]:
    """Fresh networks of a scenario's training, one per network-owning fleet, each from its
    own seed, with an empty buffer."""
    cfg, size, out = profile.dqn, profile.control.state_size, []
    for network in profile.networks():
        key = fleet_key(profile, network)
        learner = Learner.new(cfg, size, network_seed(profile, scenario, key))
        buffer = ReplayBuffer(cfg.buffer_size, size)
        fleets = tuple(k for k, f in enumerate(profile.av_fleets()) if f.network == network)
        every = len(fleets) == len(profile.av_fleets())
        out.append(FleetLearner(network, key, learner, buffer, fleets=fleets, every_fleet=every))
    return out
