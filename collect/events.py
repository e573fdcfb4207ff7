"""TensorBoard event files of the built-in training: a view for the tools RL users watch, beside
the run (`<lake>/runs/run=<run>/tensorboard/scenario=<scenario>/`, `lake.layout`). The lake
stays the source of truth: the per-episode values are read back from the committed training
records, and nothing here feeds the loop (the TD statistics are read from the update's own
tensors), so a training writes the same lake with or without events.

Two event folders per scenario, each with its own step axis:
- `updates/`: per TD update (step: the network's update count), `loss` (Huber), `td_error`
  (the minibatch's mean |y - Q(s, a)|) and `q` (its mean Q(s, a));
- `episodes/`: per training episode (step: its number), `return_per_av` (`total_reward` / AVs),
  `total_reward`, `epsilon`, `learning_rate`, `mean_loss`, `mean_q` (over the round's updates),
  `lane_changes` (every vehicle's, the record's) and `lane_changes_per_vehicle`.
With several networks (fleets) each tag is prefixed by the network's fleet (`solo/loss`). A
resumed training purges the events at and after the point it resumes from, so the curves hold
each update and episode once.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from collect.fleets import FleetLearner
from lake import read
from lake.layout import tensorboard_dir


class TrainingEvents:
    """The event writers of one scenario's training, from episode `start` on."""

    def __init__(
        self, lake: Path, run: str, scenario: str, nets: list[FleetLearner], start: int
    ) -> None:
        from torch.utils.tensorboard import SummaryWriter  # tensorboard only where it is used

        self.lake, self.run, self.scenario = lake, run, scenario
        folder = tensorboard_dir(lake, run, scenario)
        first_update = min((net.learner.updates for net in nets), default=0)
        self.updates = SummaryWriter(str(folder / "updates"), purge_step=first_update)
        self.episodes = SummaryWriter(str(folder / "episodes"), purge_step=start)
        self.prefix = {net.network: f"{net.network}/" if len(nets) > 1 else "" for net in nets}
        self._q: list[float] = []

    def update(self, net: FleetLearner, loss: float, td_error: float, q: float) -> None:
        """One TD update of `net` (its update count already advanced)."""
        p, step = self.prefix[net.network], net.learner.updates
        self.updates.add_scalar(f"{p}loss", loss, step)
        self.updates.add_scalar(f"{p}td_error", td_error, step)
        self.updates.add_scalar(f"{p}q", q, step)
        self._q.append(q)

    def round_done(self, episodes: list[int]) -> None:
        """The round's episodes, once committed: their records, read back from the lake."""
        mean_q = sum(self._q) / len(self._q) if self._q else None
        self._q = []
        for e in episodes:
            record = read.record(self.lake, self.run, "train", self.scenario, e)
            if record is not None:
                self._episode(e, record, mean_q)
        self.episodes.flush()
        self.updates.flush()

    def _episode(self, e: int, record: dict[str, Any], mean_q: float | None) -> None:
        values = {
            "return_per_av": record["total_reward"] / max(record["n_av"], 1),
            "total_reward": record["total_reward"],
            "epsilon": record["epsilon"],
            "learning_rate": record["learning_rate"],
            "mean_loss": record["mean_loss"],
            "mean_q": mean_q,
            "lane_changes": record["lane_changes"],
            "lane_changes_per_vehicle": record["lane_changes"] / max(record["n_vehicles"], 1),
        }
        for tag, value in values.items():
            if value is not None:
                self.episodes.add_scalar(tag, value, e)

    def close(self) -> None:
        self.updates.close()
        self.episodes.close()
