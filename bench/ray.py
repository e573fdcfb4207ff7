"""`make bench`, sweep part: how a sweep scales with workers, and Ray against the local pool.

The same work each time: `EPISODES` baseline episodes of `d70_av75` at the paper's length
(1200 s, 130 vehicles), each its own job, into a fresh lake. It runs on the local pool with 1
and with 2 workers, and on a two-node Ray cluster started on this machine (one CPU per node,
every process on 127.0.0.1), interleaved, `REPEATS` times; the median wall time of each is
kept. Wall time runs from the executor's start (worker processes, Ray's connection) to the
last commit, so it includes what a sweep pays to start. The pools also run twice the work: the
difference is the episodes' own cost (`sweep_speedup_2_workers_marginal`), the rest each
sweep's start-up; beside them, the `sumo` binary alone against two side by side
(`bare_sumo_speedup_2_processes`), the machine's own ceiling for two processes.
"""

from __future__ import annotations

import contextlib
import io
import os
import statistics
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from bench.collector import sumo_run
from bench.record import figure, print_figures, record_figures
from collect.executors import PoolExecutor, RayExecutor
from collect.profile import load_profile
from collect.seeds import eval_seed
from collect.sweep import plan, run_sweep

EPISODES = 12
REPEATS = 3
PROFILE = f"""name = "sweep_bench"
scenarios = ["d70_av75"]
phases = ["baseline"]
[sim]
sim_s = 1200.0
[eval]
episodes = {EPISODES}
"""
# the same work twice over: the difference of the two sweeps is the episodes' own cost, less
# what every sweep pays once to start (worker processes importing torch, libsumo and the lake)
LONG_PROFILE = PROFILE.replace(f"episodes = {EPISODES}", f"episodes = {2 * EPISODES}")
# Every Ray process on loopback (read by Ray at import), no usage reports, and workers at the
# pool's priority: Ray runs them at niceness 15 by default (to keep its own daemons responsive),
# which on a shared machine would measure the other users' load instead of the executor.
RAY_ENV = {
    "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
    "RAY_USAGE_STATS_ENABLED": "0",
    "RAY_worker_niceness": "0",
}
NODE = {"node_ip_address": "127.0.0.1", "num_cpus": 1, "object_store_memory": 80 * 1024**2}


def _sweep(folder: Path, make_executor, long: bool = False) -> tuple[float, int]:
    """Wall time [s] and rows of one sweep of the work (`long`: twice as many episodes) into a
    fresh lake under `folder`."""
    profile = load_profile(folder / ("sweep_bench_long.toml" if long else "sweep_bench.toml"))
    lake = Path(tempfile.mkdtemp(dir=folder))
    jobs = plan(profile, profile.scenarios, profile.phases)
    t0 = time.perf_counter()
    with contextlib.redirect_stderr(io.StringIO()):  # the progress bar
        summary = run_sweep(profile, lake, "bench", jobs, make_executor())
    wall = time.perf_counter() - t0
    if summary.failures or summary.episodes != profile.eval.episodes:
        raise RuntimeError(f"sweep bench: {summary.episodes} episodes, {summary.failures}")
    return wall, summary.rows


def _bare_pair(folder: Path) -> tuple[float, float]:
    """Wall [s] of the `sumo` binary running one episode of the work alone, and of two running
    side by side (each in its own folder): what the machine itself gives two processes."""
    profile = load_profile(folder / "sweep_bench.toml")
    one, two = folder / "bare_a", folder / "bare_b"
    one.mkdir(exist_ok=True)
    two.mkdir(exist_ok=True)
    seeds = eval_seed(profile, 0), eval_seed(profile, 1)
    t0 = time.perf_counter()
    sumo_run(profile, seeds[0], one, fcd=False)
    alone = time.perf_counter() - t0
    with ThreadPoolExecutor(2) as pool:  # each thread waits on its own sumo process
        t0 = time.perf_counter()
        list(pool.map(lambda seed, f: sumo_run(profile, seed, f, fcd=False), seeds, (one, two)))
        pair = time.perf_counter() - t0
    return alone, pair


def sweep_figures() -> list[dict]:
    os.environ.update(RAY_ENV)
    from ray.cluster_utils import Cluster

    walls: dict[str, list[float]] = {"pool_1": [], "pool_2": [], "ray_2_nodes": []}
    long: dict[str, list[float]] = {"pool_1": [], "pool_2": []}
    bare: list[float] = []  # two bare SUMO processes side by side against one alone
    cluster = Cluster(initialize_head=True, head_node_args=NODE | {"include_dashboard": False})
    try:
        cluster.add_node(**NODE)
        cluster.wait_for_nodes()
        with tempfile.TemporaryDirectory(prefix="ringlake-bench-") as tmp:
            folder = Path(tmp)
            (folder / "sweep_bench.toml").write_text(PROFILE)
            (folder / "sweep_bench_long.toml").write_text(LONG_PROFILE)
            for _ in range(REPEATS):
                wall, rows = _sweep(folder, lambda: PoolExecutor(1))
                walls["pool_1"].append(wall)
                walls["pool_2"].append(_sweep(folder, lambda: PoolExecutor(2))[0])
                walls["ray_2_nodes"].append(
                    _sweep(folder, lambda: RayExecutor(cluster.address, None))[0]
                )
                long["pool_1"].append(_sweep(folder, lambda: PoolExecutor(1), long=True)[0])
                long["pool_2"].append(_sweep(folder, lambda: PoolExecutor(2), long=True)[0])
                for _ in range(3):
                    alone, pair = _bare_pair(folder)
                    bare.append(2 * alone / pair)
    finally:
        cluster.shutdown()
    rate = {name: rows / statistics.median(w) for name, w in walls.items()}
    # per pool: the long sweep's extra time is the extra episodes' own; the rest is start-up
    extra = {n: statistics.median(long[n]) - statistics.median(walls[n]) for n in long}
    startup = {n: statistics.median(walls[n]) - extra[n] for n in long}
    return [
        figure("sweep_1_worker_steps_per_s", rate["pool_1"], "veh-steps/s", rate["pool_2"], "-"),
        figure("sweep_2_workers_steps_per_s", rate["pool_2"], "veh-steps/s", rate["pool_1"], "-"),
        figure(
            "sweep_ray_two_nodes_steps_per_s",
            rate["ray_2_nodes"],
            "veh-steps/s",
            rate["pool_2"],
            "-",
        ),
        figure("sweep_speedup_2_workers", rate["pool_2"] / rate["pool_1"], "ratio", 1.0, ">= 1.8"),
        figure("ray_two_nodes_vs_pool", rate["ray_2_nodes"] / rate["pool_2"], "ratio", 1.0, "-"),
        figure(
            "sweep_speedup_2_workers_marginal",
            extra["pool_1"] / extra["pool_2"],
            "ratio",
            1.0,
            "-",
        ),
        figure(
            "sweep_startup_s_1_worker",
            startup["pool_1"],
            "s",
            statistics.median(walls["pool_1"]),
            "-",
        ),
        figure(
            "sweep_startup_s_2_workers",
            startup["pool_2"],
            "s",
            statistics.median(walls["pool_2"]),
            "-",
        ),
        # the ceiling of sweep_speedup_2_workers on this machine: the same episodes in the
        # sumo binary, no Python, no lake, two at once against one
        figure("bare_sumo_speedup_2_processes", statistics.median(bare), "ratio", 1.0, "-"),
    ]


def main() -> None:
    figures = sweep_figures()
    print_figures(figures)
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"(load average during the sweeps, 1/5/15 min: {load} on {os.cpu_count()} cores)")
    record_figures(figures)


if __name__ == "__main__":
    main()
