"""Re-simulate one committed episode from the lake's own records and compare its steps hash.

Everything an episode depends on is in the lake: the run's profile snapshot (`run.json`), the
episode's seed (its `episodes` record) and its actions (its `steps`). A baseline episode is
re-simulated as it ran, an evaluation episode with the checkpoints it names, greedily (so the
policy is checked too), a comparator (`keep`, `random`, `seek`) with its policy and seed, and a
training episode with its recorded actions (the network that chose them has moved on), which
checks the simulation and the rewards. Each is the built-in loop (`collect.train.run_loop`)
with nothing written.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from collect.profile import profile_from_dict
from collect.train import hash_episode, phase_policies, resimulate_training_episode
from lake import read
from lake.writer import run_json_path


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
    record = read.record(lake, run, phase, scenario, episode)
    if record is None:
        raise VerifyError(f"{phase} {scenario} episode {episode} of run {run!r}: not committed")
    run_json = run_json_path(lake, run)
    if not run_json.exists():
        raise VerifyError(f"run {run!r}: no run.json in {lake}")
    profile = profile_from_dict(json.loads(run_json.read_text())["profile"])
    if phase == "train":
        resimulated, recorded = resimulate_training_episode(profile, lake, run, scenario, episode)
        return Verdict(recorded, resimulated)
    policies, _ = phase_policies(profile, lake, run, phase, scenario, record["checkpoint"])
    digest = hash_episode(profile, lake, run, phase, scenario, episode, record["seed"], policies)
    return Verdict(record["steps_sha256"], digest)
