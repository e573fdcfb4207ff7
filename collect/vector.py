"""K environments stepped together, each in a process of its own, as a vector environment does.

The built-in loop (`collect.train.run_loop`) drives `Envs`: `reset` starts one episode per
environment, `step` carries out one action array per environment, and `finish` ends each
episode (after the learner's checkpoint): committed into the lake, or, for a re-simulation,
only its steps hash. An environment is a `RingEnv` (`collect.env`) with what its episode is
written to (`EnvSlot`), so a vector's environment is the very object outside agents drive.

- `LocalEnvs`: one environment in this process (the serial protocol, evaluation, baselines);
- `ProcessEnvs(K)`: K spawned processes of this machine, each holding one environment (libsumo
  holds one simulation per process and is not thread-safe);
- `RayEnvs(K)`: K Ray actors of one CPU each, anywhere on the cluster.

The environments' processes import neither torch nor the learner: the network stays with the
loop, which sends actions and receives observations.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import traceback
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from collect.env import Observation, Progress, RingEnv
from collect.orphans import start_worker
from lake.writer import (
    AlreadyCommitted,
    EpisodeWriter,
    StepsHasher,
    abort_unfinished,
    episode_record,
)


class CommitMismatch(RuntimeError):
    """An episode played again (a round cut short, replayed) whose steps differ from the
    committed ones: the training cannot resume."""


class EnvSlot:
    """One environment of a vector, and what its current episode is written to: the lake (a
    writer, committed by `finish` after the learner's checkpoint) or only a steps hash."""

    def __init__(
        self,
        profile: Any,
        scenario: str,
        phase: str,
        lake: Path,
        run: str,
        progress: Progress | None = None,
    ) -> None:
        self.env = RingEnv(profile, scenario, phase, progress=progress)
        self.lake, self.run = Path(lake), run
        self._writer: EpisodeWriter | None = None
        self._hasher: StepsHasher | None = None

    def reset(self, seed: int, episode: int, record: bool) -> Observation:
        self._drop()
        env = self.env
        if record:
            level = env.profile.lake.compression_level
            self._writer = EpisodeWriter(self.lake, self.run, env.phase, env.scenario, episode,
                                         level)  # fmt: skip
            write = self._writer.write_steps
        else:
            self._hasher = StepsHasher()
            write = self._hasher.update
        return env.reset_arrays(seed, episode=episode, write=write)

    def step(self, action: np.ndarray) -> Observation:
        return self.env.step_arrays(action)

    def finish(self, extras: dict[str, Any]) -> dict[str, Any] | str | None:
        """End the episode: re-simulated, its steps hash; recorded, its commit with the
        record's `extras` ({"rows", "wall_s"}), or None where it was committed before (played
        again in a round cut short: its steps must hash as the committed ones do)."""
        env = self.env
        if env.finished is None:
            raise RuntimeError(f"{env.phase} {env.scenario} episode {env.episode}: not finished")
        if self._hasher is not None:
            hasher, self._hasher = self._hasher, None
            return hasher.hexdigest()
        writer, self._writer = self._writer, None
        committed = episode_record(self.lake, self.run, env.phase, env.scenario, env.episode)
        if committed is not None:
            writer.abort()
            if writer.steps_sha256 != committed["steps_sha256"]:
                raise CommitMismatch(
                    f"{env.phase} {env.scenario} episode {env.episode}: played again, its steps "
                    "differ from the lake's; the training cannot resume"
                )
            return None
        record = env.finished.record | extras
        with writer:
            try:
                writer.commit(env.finished.vehicles, record)
            except AlreadyCommitted:  # another writer of the same episode was first: skip it
                return None
        return {"rows": writer.rows, "wall_s": record["wall_s"]}

    def _drop(self) -> None:
        if self._writer is not None:
            self._writer.abort()
        self._writer = self._hasher = None

    def close(self) -> None:
        self._drop()
        self.env.close()


class Envs(Protocol):
    """K environments of one scenario and phase, used as a context manager."""

    size: int

    def __enter__(self) -> Envs: ...

    def __exit__(self, *exc: object) -> None: ...

    def reset(self, seeds: list[int], episodes: list[int], record: bool) -> list[Observation]:
        """Start one episode in each of the first len(seeds) environments."""

    def step(self, actions: list[np.ndarray]) -> list[Observation]:
        """One step of each started environment."""

    def finish(self, extras: list[dict[str, Any]]) -> list[Any]:
        """End each started environment's episode (`EnvSlot.finish`)."""


class LocalEnvs:
    """One environment in this process."""

    size = 1

    def __init__(self, slot: EnvSlot) -> None:
        self.slot = slot

    def __enter__(self) -> LocalEnvs:
        return self

    def __exit__(self, *exc: object) -> None:
        self.slot.close()

    def reset(self, seeds: list[int], episodes: list[int], record: bool) -> list[Observation]:
        (seed,), (episode,) = seeds, episodes
        return [self.slot.reset(seed, episode, record)]

    def step(self, actions: list[np.ndarray]) -> list[Observation]:
        return [self.slot.step(actions[0])]

    def finish(self, extras: list[dict[str, Any]]) -> list[Any]:
        return [self.slot.finish(extras[0])]


def _serve(conn: Any, args: tuple, progress_queue: Any, parent: int) -> None:
    """An environment process: one `EnvSlot`, its methods called over `conn` until "close";
    it dies with the process that started it (`parent`), as that one dies with its driver."""
    start_worker(parent)
    scenario, phase = args[1], args[2]

    def progress(episode: int, t: float | None) -> None:
        if progress_queue is not None:
            progress_queue.put((phase, scenario, episode, t))

    slot = EnvSlot(*args, progress=progress)
    try:
        while True:
            method, payload = conn.recv()
            if method == "close":
                break
            try:
                conn.send(("ok", getattr(slot, method)(*payload)))
            except Exception as e:  # noqa: BLE001 - handed to the loop, which raises it
                conn.send(("error", (e, traceback.format_exc())))
    finally:
        slot.close()
        abort_unfinished()  # a writer SIGTERM stopped before the slot held it
        conn.close()


class _RemoteEnvs:
    """K environments elsewhere: each method is one call of the same name on the first
    len(payloads) environments (`_call`), answered in their order."""

    def _call(self, method: str, payloads: list[tuple]) -> list[Any]:
        raise NotImplementedError

    def reset(self, seeds: list[int], episodes: list[int], record: bool) -> list[Observation]:
        payloads = [(s, e, record) for s, e in zip(seeds, episodes, strict=True)]
        return self._call("reset", payloads)

    def step(self, actions: list[np.ndarray]) -> list[Observation]:
        return self._call("step", [(a,) for a in actions])

    def finish(self, extras: list[dict[str, Any]]) -> list[Any]:
        return self._call("finish", [(x,) for x in extras])


class ProcessEnvs(_RemoteEnvs):
    """K environments, each in a spawned process of this machine (fork would let libsumo be
    inherited), kept for the vector's life."""

    def __init__(self, k: int, args: tuple, progress_queue: Any = None) -> None:
        self.size = k
        ctx = mp.get_context("spawn")
        self._conns, self._procs = [], []
        for _ in range(k):
            mine, theirs = ctx.Pipe()
            proc = ctx.Process(
                target=_serve, args=(theirs, args, progress_queue, os.getpid()), daemon=True
            )
            proc.start()
            theirs.close()
            self._conns.append(mine)
            self._procs.append(proc)

    def __enter__(self) -> ProcessEnvs:
        return self

    def __exit__(self, *exc: object) -> None:
        if exc[0] is not None:  # stopped or failed: the environments stop too (and clean up)
            for proc in self._procs:
                proc.terminate()
        for conn in self._conns:
            try:
                conn.send(("close", ()))
            except OSError:
                pass
        for proc in self._procs:
            proc.join(timeout=10)
            if proc.is_alive():
                proc.kill()

    def _call(self, method: str, payloads: list[tuple]) -> list[Any]:
        conns = self._conns[: len(payloads)]
        for conn, payload in zip(conns, payloads, strict=True):
            conn.send((method, payload))
        answers = []
        for conn in conns:
            try:
                status, value = conn.recv()
            except EOFError:
                raise RuntimeError(f"an environment process died during {method}") from None
            answers.append((status, value))
        for status, value in answers:
            if status == "error":
                error, trace = value
                error.add_note(f"in the environment process:\n{trace}")
                raise error
        return [value for _, value in answers]


class RayEnvs(_RemoteEnvs):
    """K environments, each a Ray actor holding one CPU (the loop's own task lends its CPU)."""

    def __init__(self, k: int, args: tuple, progress_queue: Any = None) -> None:
        import ray

        self.size, self._ray = k, ray
        actor = ray.remote(_RaySlot).options(num_cpus=1)
        self._slots = [actor.remote(args, progress_queue) for _ in range(k)]

    def __enter__(self) -> RayEnvs:
        return self

    def __exit__(self, *exc: object) -> None:
        for slot in self._slots:
            self._ray.kill(slot)

    def _call(self, method: str, payloads: list[tuple]) -> list[Any]:
        slots = self._slots[: len(payloads)]
        calls = [getattr(s, method).remote(*p) for s, p in zip(slots, payloads, strict=True)]
        return self._ray.get(calls)


class _RaySlot:
    """An `EnvSlot` as a Ray actor, reporting progress to the sweep's Ray queue."""

    def __init__(self, args: tuple, progress_queue: Any) -> None:
        phase, scenario = args[2], args[1]

        def progress(episode: int, t: float | None) -> None:
            if progress_queue is not None:
                progress_queue.put((phase, scenario, episode, t))

        self.slot = EnvSlot(*args, progress=progress)

    def reset(self, seed: int, episode: int, record: bool) -> Observation:
        return self.slot.reset(seed, episode, record)

    def step(self, action: np.ndarray) -> Observation:
        return self.slot.step(action)

    def finish(self, extras: dict[str, Any]) -> Any:
        return self.slot.finish(extras)


def open_envs(
    profile: Any,
    scenario: str,
    phase: str,
    lake: Path,
    run: str,
    k: int = 1,
    on: str = "process",
    progress: Progress | None = None,
    progress_queue: Any = None,
) -> Envs:
    """`k` environments of `scenario` and `phase` writing into run `run` of `lake`: one in this
    process (reporting to `progress`), or K in processes of this machine ("process") or Ray
    actors ("ray"), reporting to the sweep's `progress_queue`."""
    args = (profile, scenario, phase, lake, run)
    if k == 1:
        return LocalEnvs(EnvSlot(*args, progress=progress))
    if on == "ray":
        return RayEnvs(k, args, progress_queue)
    return ProcessEnvs(k, args, progress_queue)
