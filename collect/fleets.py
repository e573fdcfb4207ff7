"""The AVs' fleets in the loops: which policy drives which AV, and one learner per network.

A profile's `[[fleets]]` split each episode's AVs (drawn in `collect.scenario.draw_vehicles`);
without them every AV is in one fleet, today's shared DQN. In `train` and `eval` each fleet
drives by its policy: `dqn` by its network (its own, or the one it shares), `keep` and `random`
as the comparators of the same names. A network (`FleetLearner`) is the DQN's learner with its
own replay buffer, fed only by the AVs of the fleets that drive by it, and checkpointed on its
own (`fleet_key`). The loops that use them are in `collect.train`; the DQN's parts in
`collect.dqn` know nothing of fleets.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from collect.dqn import Learner, QNetwork, ReplayBuffer, epsilon_greedy, random_valid
from collect.profile import Profile
from collect.seeds import network_seed
from collect.sim import ACTION_KEEP

# An AV policy: (states, possible actions, the episode's generator) -> one action per AV (int8).
Policy = Callable[[np.ndarray, np.ndarray, np.random.Generator], np.ndarray]


def keep_lane(obs: np.ndarray, mask: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """`keep`: no AV ever asks for a lane change (action 0 every step)."""
    return np.full(len(mask), ACTION_KEEP, np.int8)


def uniform_random(obs: np.ndarray, mask: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """`random`: a uniformly random possible action per AV, from the episode's generator."""
    return random_valid(mask, rng).astype(np.int8)


# The policies that need no network: the comparator phases, and fleets of these policies.
SCRIPTED: dict[str, Policy] = {"keep": keep_lane, "random": uniform_random}


def greedy(online: QNetwork, eps: float = 0.0) -> Policy:
    """A network's policy: epsilon-greedy with `eps` (0: the trained DQN of `eval`); it acts
    with the network as it is at each call, so a learner's updates show at once."""

    def act(obs: np.ndarray, mask: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return epsilon_greedy(online, obs, mask, eps, rng)

    return act


def fleet_policies(profile: Profile, networks: dict[str, Policy]) -> tuple[Policy, ...]:
    """One policy per fleet (`Profile.av_fleets` order): a dqn fleet's network's from
    `networks` (by owner), the others' scripted."""
    return tuple(
        networks[f.network] if f.network else SCRIPTED[f.policy] for f in profile.av_fleets()
    )


def act(
    policies: Sequence[Policy],
    av_fleet: np.ndarray,
    obs: np.ndarray,
    mask: np.ndarray,
    rng: np.random.Generator,
) -> np.ndarray:
    """Each AV's action (int8) by its fleet's policy; one policy drives every AV. `av_fleet`
    is the fleet code of each AV (row). Fleets draw from `rng` in declaration order."""
    if len(policies) == 1:
        return policies[0](obs, mask, rng)
    chosen = np.full(len(mask), ACTION_KEEP, np.int8)
    for k, policy in enumerate(policies):
        rows = np.flatnonzero(av_fleet == k)
        if len(rows):
            chosen[rows] = policy(obs[rows], mask[rows], rng)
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

    def rows(self, profile: Profile, av_fleet: np.ndarray) -> np.ndarray:
        """The AV rows (of `av_fleet`) whose transitions this network learns from."""
        mine = [k for k, f in enumerate(profile.av_fleets()) if f.network == self.network]
        return np.flatnonzero(np.isin(av_fleet, mine))


def new_learners(profile: Profile, scenario: str) -> list[FleetLearner]:
    """Fresh networks of a scenario's training, one per network-owning fleet, each from its
    own seed, with an empty buffer."""
    cfg, out = profile.dqn, []
    for network in profile.networks():
        key = fleet_key(profile, network)
        learner = Learner.new(cfg, network_seed(profile, scenario, key))
        buffer = ReplayBuffer(cfg.buffer_size, cfg.state_size)
        out.append(FleetLearner(network, key, learner, buffer))
    return out
