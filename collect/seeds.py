"""Every seed of a collection, derived from the profile's one `seed`, and the seeding block.

An episode's seed drives everything random in it: SUMO (`--seed`), the vehicle draws
(`collect.scenario.draw_vehicles`) and, through `seed_episode`, Python's, numpy's and torch's
generators (exploration and minibatches draw from the numpy generator it returns). The only
other seed is the network initialisation of a scenario's training (one per network of its fleets).
"""

from __future__ import annotations

import random
import zlib

import numpy as np
import torch

from collect.profile import Profile

# Training seeds stay below it (train.episodes < 1e6), so training and evaluation seeds differ.
EVAL_SEED_OFFSET = 1_000_000


def train_seed(profile: Profile, episode: int) -> int:
    return profile.seed + episode


def eval_seed(profile: Profile, episode: int) -> int:
    """The seed of evaluation episode `episode`, shared by its baseline twin."""
    return profile.seed + EVAL_SEED_OFFSET + episode


def network_seed(profile: Profile, scenario: str, fleet: str | None = None) -> int:
    """The seed of a scenario's network initialisation: of the fleet `fleet`'s network, or of
    the one network of a profile without fleets (None)."""
    name = scenario if fleet is None else f"{scenario}/fleet={fleet}"
    return (profile.seed + zlib.crc32(name.encode())) % 2**31


def learner_rng(seed: int) -> np.random.Generator:
    """The generator of the minibatches a learner draws in the round whose first training
    episode has seed `seed` (apart from the episodes' exploration draws, so that an episode's
    actions depend only on its own generator and the network)."""
    return np.random.default_rng((seed, 1))


def seed_episode(seed: int) -> np.random.Generator:
    """Seed Python's and torch's generators from `seed`; numpy's generator for the episode."""
    random.seed(seed)
    torch.manual_seed(seed)
    return np.random.default_rng(seed)
