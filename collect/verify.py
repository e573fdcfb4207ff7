"""Re-simulate one committed episode from the lake's own records and compare its steps hash.

Everything an episode depends on is in the lake: the run's profile snapshot (`run.json`), the
episode's seed (its `episodes` record) and its actions (its `steps`). A baseline episode is
re-simulated as it ran, an evaluation episode with the checkpoint it names, greedily (so the
policy is checked too), a comparator (`keep`, `random`) with its policy and seed, and a
training episode with its recorded actions (the network that chose them has moved on), which
checks the simulation and the rewards.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import torch

from collect.dqn import q_network
from collect.fleets import fleet_policies, greedy
from collect.profile import profile_from_dict
from collect.train import (
    CHECKPOINT_SEP,
    COMPARATORS,
    play_evaluation,
    resimulate_training_episode,
)
from lake.writer import StepsHasher, episode_record, run_json_path


class VerifyError(ValueError):
    """An episode that cannot be re-simulated (its run or its commit record is missing)."""


@dataclass(frozen=True)
class Verdict:
    recorded: str
    resimulated: str

    @property
    def ok(self) -> bool:
        return self.recorded == self.resimulated


def verify_episode(lake: Path, run: str, phase: str, scenario: str, episode: int) -> Verdict:
    record = episode_record(lake, run, phase, scenario, episode)
    if record is None:
        raise VerifyError(f"{phase} {scenario} episode {episode} of run {run!r}: not committed")
    run_json = run_json_path(lake, run)
    if not run_json.exists():
        raise VerifyError(f"run {run!r}: no run.json in {lake}")
    profile = profile_from_dict(json.loads(run_json.read_text())["profile"])
    if phase == "train":
        resimulated, recorded = resimulate_training_episode(profile, lake, run, scenario, episode)
        return Verdict(recorded, resimulated)
    policies = (COMPARATORS[phase],) if phase in COMPARATORS else None
    if phase == "eval":  # the networks' checkpoints the record names, in the profile's order
        networks = {}
        names = record["checkpoint"].split(CHECKPOINT_SEP)
        for network, name in zip(profile.networks(), names, strict=True):
            online = q_network(profile.dqn)
            online.load_state_dict(torch.load(Path(lake) / name, weights_only=False)["online"])
            networks[network] = greedy(online)
        policies = fleet_policies(profile, networks)
    hasher = StepsHasher()
    play_evaluation(profile, scenario, episode, record["seed"], policies, hasher.update)
    return Verdict(record["steps_sha256"], hasher.hexdigest())
