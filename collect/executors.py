"""Where a sweep's jobs run: a local process pool (the default) or a Ray cluster.

Both implement one small interface (`Executor`): take a job, run it as
`run_job(profile, lake, run, job)` in a worker process of its own (libsumo holds one simulation
per process and is not thread-safe, so a worker runs one job at a time), report the progress
the job sends, and hand back each finished job with its per-episode results or its failure.
`collect.sweep.run_sweep` schedules the jobs (dependencies, progress bar, summary) the same way
on both, so resume and the lake are the same whatever the executor: each job commits its own
episodes atomically and skips those already committed.

On Ray every job is one task with one CPU; a task whose worker process dies (killed, out of
memory, node lost) is run again by Ray, and the rerun skips the episodes the first attempt
committed. Failures of the job itself (an exception) are reported like the pool's, not retried.
"""

from __future__ import annotations

import importlib.util
import multiprocessing as mp
import os
import queue
import socket
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from multiprocessing.managers import SyncManager
from pathlib import Path
from typing import Any, NamedTuple, Protocol

from collect.jobs import Job, init_worker, run_job
from collect.orphans import start_worker
from collect.profile import Profile

EXECUTORS = ("pool", "ray")
RAY_TASK_RETRIES = 3  # reruns of a job whose worker process died (Ray's default for tasks)
RAY_OBJECT_STORE_BYTES = 80 * 1024**2  # a local Ray's object store: jobs return small dicts
LOOPBACK = "127.0.0.1"

# (phase, scenario, episode, simulated seconds done or None once the episode is committed)
Progress = tuple[str, str, int, float | None]


class ExecutorError(ValueError):
    """An executor that cannot start (Ray not installed, no cluster at the address)."""


class Done(NamedTuple):
    """A finished job: one result per episode (None where skipped), or why it failed."""

    job: Job
    results: list[dict[str, Any] | None] | None
    error: str | None = None


class Executor(Protocol):
    """Runs jobs in worker processes; used as a context manager around a sweep."""

    def __enter__(self) -> Executor: ...

    def __exit__(self, *exc: object) -> None: ...

    def submit(self, profile: Profile, lake: Path, run: str, job: Job) -> None:
        """Start `job`; it reports through `progress()` and ends up in `wait()`."""

    def wait(self, timeout_s: float) -> list[Done]:
        """The jobs that finished, waiting at most `timeout_s` for the first."""

    def progress(self) -> list[Progress]:
        """The progress reports that arrived since the last call."""

    def describe(self) -> str:
        """One line for the end summary: where the jobs ran."""


STOP_S = 10.0  # how long a stopped worker may take to remove its episode's files


def _stop_all(processes: list[Any]) -> None:
    """SIGTERM to each process (a worker removes its unfinished files and exits), then SIGKILL
    to any still alive after STOP_S."""
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(timeout=STOP_S)
        if process.is_alive():
            process.kill()


class PoolExecutor:
    """Up to `workers` spawned processes on this machine (fork would let libsumo be inherited);
    spawned as jobs arrive, so a sweep of fewer jobs starts fewer."""

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self._running: dict[Future, Job] = {}

    def __enter__(self) -> PoolExecutor:
        ctx = mp.get_context("spawn")
        # the manager's process (the progress queue) dies with the driver too
        self._manager = SyncManager(ctx=ctx)
        self._manager.start(start_worker, (os.getpid(),))
        self._queue = self._manager.Queue()
        self._pool = ProcessPoolExecutor(
            self.workers,
            mp_context=ctx,
            initializer=init_worker,
            initargs=(self._queue, "process", os.getpid()),
        )
        return self

    def __exit__(self, *exc: object) -> None:
        if exc[0] is not None:  # interrupted (or failed): end the running jobs, do not wait
            _stop_all(list((getattr(self._pool, "_processes", None) or {}).values()))
        self._pool.shutdown(wait=exc[0] is None, cancel_futures=True)
        self._manager.shutdown()

    def submit(self, profile: Profile, lake: Path, run: str, job: Job) -> None:
        self._running[self._pool.submit(run_job, profile, lake, run, job)] = job

    def wait(self, timeout_s: float) -> list[Done]:
        done, _ = wait(list(self._running), timeout=timeout_s, return_when=FIRST_COMPLETED)
        finished = []
        for future in done:
            job = self._running.pop(future)
            try:
                finished.append(Done(job, future.result()))
            except Exception as e:  # a failed job is reported; the others go on
                finished.append(Done(job, None, str(e)))
        return finished

    def progress(self) -> list[Progress]:
        reports = []
        while True:
            try:
                reports.append(self._queue.get_nowait())
            except queue.Empty:
                return reports

    def describe(self) -> str:
        return f"pool: {self.workers} local worker process(es)"


def _ray_job(progress: Any, profile: Profile, lake: Path, run: str, job: Job) -> tuple[str, list]:
    """The body of a Ray task: the pool worker's initialiser, then the job (and the node)."""
    import ray

    init_worker(progress, envs_on="ray")
    return ray.get_runtime_context().get_node_id(), run_job(profile, lake, run, job)


# Ray turns 127.0.0.1 into the machine's interface address unless this is "0"; then every Ray
# process binds to loopback (which also rules out `ray start --address` from another machine).
_RAY_CLUSTER_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


def is_loopback(address: str | None) -> bool:
    """Whether Ray stays on 127.0.0.1: a local Ray (no address) or a cluster there."""
    if address is None:
        return True
    host = address.rsplit(":", 1)[0]
    return host in (LOOPBACK, "localhost") or os.environ.get(_RAY_CLUSTER_ENV) == "0"


def _check_reachable(address: str) -> None:
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise ExecutorError(f"--address {address}: expected auto or HOST:PORT")
    try:
        socket.create_connection((host, int(port)), timeout=5.0).close()
    except OSError as e:
        raise ExecutorError(f"--address {address}: no Ray cluster there ({e})") from None


class RayExecutor:
    """One Ray task per job, on the cluster at `address` (`auto`: the one `ray start` made on
    this machine), or on a Ray started for this run with `workers` CPUs when `address` is None.

    Connects on construction, so that a missing cluster is reported before anything is written.
    Workers open the lake by its absolute path: every node must see the lake at that path.
    """

    def __init__(self, address: str | None, workers: int | None) -> None:
        if address is not None and workers is not None:
            raise ExecutorError(
                "--workers applies to the pool or a local Ray; with --address the cluster's "
                "CPUs decide how many jobs run at once"
            )
        if importlib.util.find_spec("ray") is None:  # not imported yet: see _connect
            raise ExecutorError("--executor ray needs Ray: pip install -e '.[ray]'")
        if address not in (None, "auto"):
            _check_reachable(address)  # ray.init would retry a dead address for minutes
        self.address = address
        self._ray = self._connect(address, workers)
        self._refs: dict[Any, Job] = {}
        self._nodes: set[str] = set()
        self._jobs = 0

    @staticmethod
    def _connect(address: str | None, workers: int | None) -> Any:
        """Ray reads its environment when first imported, so it is set before the import."""
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        loopback = is_loopback(address)
        if loopback:
            os.environ[_RAY_CLUSTER_ENV] = "0"
        import ray

        options: dict[str, Any] = {"include_dashboard": False, "log_to_driver": True}
        if loopback:
            options["_node_ip_address"] = LOOPBACK
        try:
            if address is None:
                ray.init(
                    num_cpus=workers or os.cpu_count() or 1,
                    object_store_memory=RAY_OBJECT_STORE_BYTES,
                    **options,
                )
            else:
                ray.init(address=address, **options)
        except (ConnectionError, ValueError, RuntimeError) as e:
            where = "a local Ray did not start" if address is None else "no Ray cluster there"
            raise ExecutorError(f"--address {address}: {where} ({e})") from None
        return ray

    def __enter__(self) -> RayExecutor:
        from ray.util.queue import Queue

        ray = self._ray
        self._queue = Queue(actor_options={"num_cpus": 0})
        self._task = ray.remote(_ray_job).options(
            num_cpus=1, max_retries=RAY_TASK_RETRIES, retry_exceptions=False
        )
        return self

    def __exit__(self, *exc: object) -> None:
        for ref in self._refs:
            self._ray.cancel(ref, force=True)
        self._ray.shutdown()

    def submit(self, profile: Profile, lake: Path, run: str, job: Job) -> None:
        ref = self._task.remote(self._queue, profile, Path(lake).resolve(), run, job)
        self._refs[ref] = job

    def wait(self, timeout_s: float) -> list[Done]:
        if not self._refs:
            return []
        ready, _ = self._ray.wait(list(self._refs), num_returns=len(self._refs), timeout=timeout_s)
        finished = []
        for ref in ready:
            job = self._refs.pop(ref)
            self._jobs += 1
            try:
                node, results = self._ray.get(ref)
            except self._ray.exceptions.RayTaskError as e:  # the job raised: report its error
                finished.append(Done(job, None, str(e.cause if e.cause is not None else e)))
                continue
            except self._ray.exceptions.RayError as e:  # retries used up, node lost, ...
                finished.append(Done(job, None, f"{type(e).__name__}: {e}"))
                continue
            self._nodes.add(node)
            finished.append(Done(job, results))
        return finished

    def progress(self) -> list[Progress]:
        waiting = self._queue.qsize()
        return self._queue.get_nowait_batch(waiting) if waiting else []

    def describe(self) -> str:
        where = f"the cluster at {self.address}" if self.address else "a local Ray"
        return f"ray: {self._jobs} job(s) on {len(self._nodes)} node(s) of {where}"


def make_executor(name: str, workers: int | None, address: str | None) -> Executor:
    """The executor `--executor NAME` names; raises ExecutorError on a bad combination."""
    if name == "ray":
        return RayExecutor(address, workers)
    if address is not None:
        raise ExecutorError(f"--address {address}: only with --executor ray")
    return PoolExecutor(workers or os.cpu_count() or 1)
