"""A collection's unit of work: one job per baseline, evaluation or comparator episode, one per
scenario's training; `run_job` runs one in the process it is called in (a pool worker or a Ray
task), reporting progress to the sweep's queue."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from collect.orphans import Stopped, start_worker
from collect.profile import Profile
from lake.writer import abort_unfinished


@dataclass(frozen=True)
class Job:
    phase: str
    scenario: str
    episodes: tuple[int, ...]
    after: tuple[str, ...] = ()  # keys of jobs that must finish first

    @property
    def key(self) -> str:
        return f"{self.phase}/{self.scenario}/{self.episodes[0]}"


_progress_queue: Any = None
_envs_on = "process"  # where a training's K > 1 environments live: "process" or "ray"


def init_worker(progress_queue: Any, envs_on: str = "process", driver: int | None = None) -> None:
    """A worker process's set-up: the sweep's progress queue, and where actors live; a local
    worker (`driver`: the pid of the collection that started it) dies with its driver, so that
    nothing is committed without the driver's writer lock."""
    global _progress_queue, _envs_on
    _progress_queue, _envs_on = progress_queue, envs_on
    if driver is not None:
        start_worker(driver)


def run_job(profile: Profile, lake: Path, run: str, job: Job) -> list[dict[str, Any] | None]:
    """Run one job in this process; returns one result per episode (None where skipped)."""
    from collect.train import evaluation_episode, train_scenario  # torch and SUMO: jobs only

    def progress(episode: int, t: float | None) -> None:
        if _progress_queue is not None:
            _progress_queue.put((job.phase, job.scenario, episode, t))

    try:
        if job.phase == "train":
            return train_scenario(
                profile, lake, run, job.scenario, progress, _envs_on, _progress_queue
            )
        return [
            evaluation_episode(profile, lake, run, job.phase, job.scenario, episode, progress)
            for episode in job.episodes
        ]
    except Stopped as e:  # the driver ended the collection: the episode under way cleaned up,
        abort_unfinished()  # and so does a writer its owner did not hold yet
        os._exit(e.code)
