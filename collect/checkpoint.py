"""Training checkpoints under `<lake>/checkpoints/run=<run>/scenario=<scenario>/episode-NNNNN.pt`,
one folder deeper (`fleet=<fleet>/`) per network where the profile declares fleets.

`episode-NNNNN.pt` is the learner after NNNNN training episodes: networks, optimiser, update
count, and the number of transitions each of those episodes stored (what a resume needs to put
the replay buffer back from the lake). About 1.5 MB with the paper's network; the buffer itself
is not in it. One is written after every training episode, before that episode's commit, and
the latest two are kept: a kill between the two leaves the one the resume needs.

Beside each, `episode-NNNNN.pt.sha256` holds its SHA-256, published before the checkpoint
itself; every load checks it. A damaged checkpoint (truncated, a flipped byte) raises
`CheckpointDamaged`, one line naming the file; the training then resumes from an older sound
checkpoint (or from none, at episode 0), playing the committed rounds after it again, which
must hash as the lake's and rewrite the damaged checkpoint (`collect.train.train_scenario`).
A checkpoint written before digests existed loads unchecked but for torch's own errors.
"""

from __future__ import annotations

import hashlib
import io
from pathlib import Path

import torch

from collect.dqn import Learner
from lake.layout import checkpoint_dir, checkpoint_path, is_temp, parse_checkpoint
from lake.publish import publish, publish_text
from lake.writer import file_sha256, is_committed

KEEP_CHECKPOINTS = 2


class CheckpointError(RuntimeError):
    """A checkpoint a training or evaluation needs is missing or damaged."""


class CheckpointDamaged(CheckpointError):
    """A checkpoint whose bytes differ from its SHA-256, or that torch cannot read."""


def digest_path(path: Path) -> Path:
    """The file beside a checkpoint that holds its SHA-256."""
    return path.with_name(path.name + ".sha256")


def read_checkpoint(path: Path) -> dict:
    """A checkpoint's state, its SHA-256 checked; CheckpointDamaged names the file."""
    data = path.read_bytes()
    digest = digest_path(path)
    name = "/".join(path.parts[-4:])  # run=/scenario=/[fleet=/]episode-NNNNN.pt: enough to find it
    if digest.exists():
        expected = digest.read_text().strip()
        if hashlib.sha256(data).hexdigest() != expected:
            raise CheckpointDamaged(
                f"checkpoint {name}: damaged ({len(data)} bytes whose SHA-256 differs from "
                f"{digest.name})"
            )
    try:
        return torch.load(io.BytesIO(data), weights_only=False)
    except Exception as e:  # noqa: BLE001 - whatever torch says, the file is unreadable
        reason = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise CheckpointDamaged(f"checkpoint {name}: unreadable ({reason})") from None


def is_sound(path: Path) -> bool:
    """Whether the checkpoint at `path` exists and loads with its SHA-256."""
    try:
        read_checkpoint(path)
    except (OSError, CheckpointDamaged):
        return False
    return True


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

    def write(temp: Path) -> None:  # the digest is published first: a checkpoint always has one
        torch.save(state, temp)
        publish_text(digest_path(path), file_sha256(temp) + "\n")

    publish(path, write)
    for _, old in checkpoints(lake, run, scenario, fleet)[:-KEEP_CHECKPOINTS]:
        _remove(old)
    return path


def _remove(path: Path) -> None:
    path.unlink(missing_ok=True)
    digest_path(path).unlink(missing_ok=True)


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
    state = read_checkpoint(path)
    learner.load_state_dict(state)
    return state["stored"]


def remove_checkpoints_after(
    lake: Path, run: str, scenario: str, trained: int, fleet: str | None = None
) -> None:
    """Remove checkpoints of episodes that were never committed, and unpublished temp files."""
    for done, path in checkpoints(lake, run, scenario, fleet):
        if done > trained:
            _remove(path)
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
    learner.load_state_dict(read_checkpoint(path))
