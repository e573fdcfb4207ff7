"""`make bench`, sweep part: how a sweep scales with workers, and Ray against the local pool.

The same work each time: `EPISODES` baseline episodes of `d70_av75` at the paper's length
(1200 s, 130 vehicles), each its own job, into a fresh lake. It runs on the local pool with 1
and with 2 workers, and on a two-node Ray cluster started on this machine (one CPU per node,
every process on 127.0.0.1), interleaved, `REPEATS` times; the median wall time of each is
kept. Wall time runs from the executor's start (worker processes, Ray's connection) to the
last commit, so it includes what a sweep pays to start.
"""

from __future__ import annotations

import contextlib
import io
import os
import statistics
import tempfile
import time
from pathlib import Path

from bench.record import figure, print_figures, record_figures
from collect.executors import PoolExecutor, RayExecutor
from collect.profile import load_profile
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
# Every Ray process on loopback (read by Ray at import), no usage reports, and workers at the
# pool's priority: Ray runs them at niceness 15 by default (to keep its own daemons responsive),
# which on a shared machine would measure the other users' load instead of the executor.
RAY_ENV = {
    "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
    "RAY_USAGE_STATS_ENABLED": "0",
    "RAY_worker_niceness": "0",
}
NODE = {"node_ip_address": "127.0.0.1", "num_cpus": 1, "object_store_memory": 80 * 1024**2}


def _sweep(folder: Path, make_executor) -> tuple[float, int]:
    """Wall time [s] and rows of one sweep of the work into a fresh lake under `folder`."""
    profile = load_profile(folder / "sweep_bench.toml")
    lake = Path(tempfile.mkdtemp(dir=folder))
    jobs = plan(profile, profile.scenarios, profile.phases)
    t0 = time.perf_counter()
    with contextlib.redirect_stderr(io.StringIO()):  # the progress bar
        summary = run_sweep(profile, lake, "bench", jobs, make_executor())
    wall = time.perf_counter() - t0
    if summary.failures or summary.episodes != EPISODES:
        raise RuntimeError(f"sweep bench: {summary.episodes} episodes, {summary.failures}")
    return wall, summary.rows


def sweep_figures() -> list[dict]:
    os.environ.update(RAY_ENV)
    from ray.cluster_utils import Cluster

    walls: dict[str, list[float]] = {"pool_1": [], "pool_2": [], "ray_2_nodes": []}
    cluster = Cluster(initialize_head=True, head_node_args=NODE | {"include_dashboard": False})
    try:
        cluster.add_node(**NODE)
        cluster.wait_for_nodes()
        with tempfile.TemporaryDirectory(prefix="ringlake-bench-") as tmp:
            folder = Path(tmp)
            (folder / "sweep_bench.toml").write_text(PROFILE)
            for _ in range(REPEATS):
                wall, rows = _sweep(folder, lambda: PoolExecutor(1))
                walls["pool_1"].append(wall)
                walls["pool_2"].append(_sweep(folder, lambda: PoolExecutor(2))[0])
                walls["ray_2_nodes"].append(
                    _sweep(folder, lambda: RayExecutor(cluster.address, None))[0]
                )
    finally:
        cluster.shutdown()
    rate = {name: rows / statistics.median(w) for name, w in walls.items()}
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
    ]


def main() -> None:
    figures = sweep_figures()
    print_figures(figures)
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"(load average during the sweeps, 1/5/15 min: {load} on {os.cpu_count()} cores)")
    record_figures(figures)


if __name__ == "__main__":
    main()
