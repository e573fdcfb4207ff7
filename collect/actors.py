"""Where a training's actors run: `train.actors = K` simulations of one scenario per round.

A round of `collect.train.train_scenario` hands its K episodes (`Act`: episode number, the
online network's weights at the round's start, epsilon) to `Actors.play`, which plays them
at once, one simulation per process (libsumo holds one per process and is not thread-safe),
and returns them in episode order. An actor writes nothing: its episode (steps, vehicles,
transitions) goes back to the learner, which learns from it and commits it. So what an actor
returns depends only on its `Act`, and a retried or re-run actor returns the same.

- `ProcessActors(K)`: K spawned processes of this machine, started once per training (the
  pool executor, and a training run directly).
- `RayActors()`: one Ray task per episode, one CPU each, anywhere on the cluster (the Ray
  executor); a task whose worker dies is run again by Ray.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:  # collect.train imports torch and SUMO: only in the processes that run them
    from collect.train import Act, Played

RAY_ACTOR_RETRIES = 3  # runs of an actor task whose worker process died

_progress_queue: Any = None  # where an actor process reports its progress (the sweep's queue)


class Actors(Protocol):
    """Used as a context manager around a training's rounds."""

    def __enter__(self) -> Actors: ...

    def __exit__(self, *exc: object) -> None: ...

    def play(self, acts: list[Act]) -> list[Played]:
        """Play `acts` at once; their episodes in the order of `acts`."""


def _init(progress_queue: Any) -> None:
    global _progress_queue
    _progress_queue = progress_queue


def _play(act: Act, progress_queue: Any = None) -> Played:
    """An actor's episode, reporting (phase, scenario, episode, t) to the sweep's queue."""
    from collect.train import play_training_episode

    queue = progress_queue if progress_queue is not None else _progress_queue

    def progress(episode: int, t: float | None) -> None:
        if queue is not None:
            queue.put(("train", act.scenario, episode, t))

    return play_training_episode(act, progress)


def open_actors(
    on: str, k: int, progress_queue: Any = None
) -> Actors | contextlib.nullcontext[None]:
    """The actors of a training with `k` of them (None for one: the serial protocol), on
    "process" (this machine) or "ray" (the cluster the job runs on), as a context manager."""
    if k == 1:
        return contextlib.nullcontext(None)
    return RayActors(progress_queue) if on == "ray" else ProcessActors(k, progress_queue)


class ProcessActors:
    """`k` spawned processes on this machine, kept for the training's rounds."""

    def __init__(self, k: int, progress_queue: Any = None) -> None:
        ctx = mp.get_context("spawn")  # fork would let libsumo be inherited
        self._pool = ProcessPoolExecutor(
            k, mp_context=ctx, initializer=_init, initargs=(progress_queue,)
        )

    def __enter__(self) -> ProcessActors:
        return self

    def __exit__(self, *exc: object) -> None:
        self._pool.shutdown(cancel_futures=True)

    def play(self, acts: list[Act]) -> list[Played]:
        return list(self._pool.map(_play, acts))


class RayActors:
    """One Ray task of one CPU per episode (the training's own task waits without its CPU)."""

    def __init__(self, progress_queue: Any = None) -> None:
        import ray

        self._ray, self._queue = ray, progress_queue
        self._task = ray.remote(_play).options(num_cpus=1, max_retries=RAY_ACTOR_RETRIES)

    def __enter__(self) -> RayActors:
        return self

    def __exit__(self, *exc: object) -> None:
        pass

    def play(self, acts: list[Act]) -> list[Played]:
        return self._ray.get([self._task.remote(act, self._queue) for act in acts])
