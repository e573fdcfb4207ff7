"""Training checkpoints under `<lake>/checkpoints/run=<run>/scenario=<scenario>/episode-NNNNN.pt`,
one folder deeper (`fleet=<fleet>/`) per network where the profile declares fleets.

`episode-NNNNN.pt` is the learner after NNNNN training episodes: networks, optimiser, update
count, and the number of transitions each of those episodes stored (what a resume needs to put
the replay buffer back from the lake). About 1.5 MB with the paper's network; the buffer itself
is not in it. One is written after every training episode, before that episode's commit, and
the latest two are kept: a kill between the two leaves the one the resume needs.
"""

from __future__ import annotations

from pathlib import Path

import torch

from collect.dqn import Learner
from lake.layout import checkpoint_dir, checkpoint_path, is_temp, parse_checkpoint
from lake.publish import publish
from lake.writer import is_committed

KEEP_CHECKPOINTS = 2


class CheckpointError(RuntimeError):
    """A checkpoint a training or evaluation needs is missing."""


def checkpoints(
    lake: Path, run: str, scenario: str, fleet: str | None = None
) -> list[tuple[int, Path]]:
    """(episodes trained, path) of every checkpoint of a scenario (of its fleet `fleet`'s
    network), oldest first."""
    folder = checkpoint_dir(lake, run, scenario, fleet)
    found = [(n, p) for p in folder.glob("*.pt") if (n := parse_checkpoint(p)) is not None]
    return sorted(found)


def save_checkpoint(
    lake: Path,
    run: str,
    scenario: str,
    trained: int,
    learner: Learner,
    stored: list[int],
    fleet: str | None = None,
) -> Path:
    """Write the checkpoint after `trained` episodes atomically; keep the latest two."""
    path = checkpoint_path(lake, run, scenario, trained, fleet)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = learner.state_dict() | {"trained": trained, "stored": list(stored)}
    publish(path, lambda temp: torch.save(state, temp))
    for _, old in checkpoints(lake, run, scenario, fleet)[:-KEEP_CHECKPOINTS]:
        old.unlink()
    return path


def load_checkpoint(
    lake: Path, run: str, scenario: str, trained: int, learner: Learner, fleet: str | None = None
) -> list[int]:
    """Restore `learner` after `trained` episodes; the transitions each of them stored."""
    path = checkpoint_path(lake, run, scenario, trained, fleet)
    if not path.exists():
        whose = scenario if fleet is None else f"{scenario} fleet {fleet}"
        raise CheckpointError(
            f"{whose}: {trained} training episodes are committed but their checkpoint "
            f"{path.name} is missing; the training cannot resume"
        )
    state = torch.load(path, weights_only=False)
    learner.load_state_dict(state)
    return state["stored"]


def remove_checkpoints_after(
    lake: Path, run: str, scenario: str, trained: int, fleet: str | None = None
) -> None:
    """Remove checkpoints of episodes that were never committed, and unpublished temp files."""
    for done, path in checkpoints(lake, run, scenario, fleet):
        if done > trained:
            path.unlink()
    folder = checkpoint_dir(lake, run, scenario, fleet)
    for temp in (p for p in folder.glob("*") if is_temp(p)) if folder.exists() else ():
        temp.unlink(missing_ok=True)


def final_checkpoint(
    lake: Path, run: str, scenario: str, episodes: int, learner: Learner, fleet: str | None = None
) -> str:
    """Load the checkpoint after all `episodes` into `learner`; its path relative to the lake."""
    saved = checkpoints(lake, run, scenario, fleet)
    if (
        not saved
        or saved[-1][0] != episodes
        or not is_committed(lake, run, "train", scenario, episodes - 1)
    ):
        done = saved[-1][0] - 1 if saved else 0
        raise CheckpointError(
            f"{scenario}: evaluation needs the trained policy ({done} of {episodes} training "
            "episodes done); run phase train first"
        )
    load_checkpoint(lake, run, scenario, episodes, learner, fleet)
    return saved[-1][1].relative_to(lake).as_posix()


def load_named_checkpoint(lake: Path, name: str, learner: Learner) -> None:
    """Load the checkpoint at `name` (relative to the lake, as an evaluation record names it)
    into `learner`."""
    path = Path(lake) / name
    if not path.exists():
        raise CheckpointError(f"checkpoint {name}: missing from the lake")
    learner.load_state_dict(torch.load(path, weights_only=False))
