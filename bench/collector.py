"""The collector against SUMO writing its own FCD Parquet (`python -m bench.collector`).

Both record the same `d70_av75` episode (same network, vehicles, seed, length). SUMO runs as
its own process with `--fcd-output x.parquet`, which is as fast as recording gets (the bare
simulation is the limit, also measured); the collector additionally sets every AV's headway
each step and records leaders, gaps and more columns. Each side runs three times, interleaved,
and the median is kept.
"""

from __future__ import annotations

import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import pyarrow.parquet as pq

from bench.record import figure, print_figures, record_figures
from collect.network import sumo_binary, write_network
from collect.profile import Profile, load_profile
from collect.scenario import HV, draw_vehicles
from collect.seeds import eval_seed
from collect.sim import departure, ring_routes, vehicle_id
from collect.train import evaluation_episode
from lake.writer import episode_file

SCENARIO = "d70_av75"
REPEATS = 3


def _routes_xml(profile: Profile, seed: int, scenario: str = SCENARIO) -> str:
    """The episode's vehicles for the sumo binary: one type per vehicle carries its max speed."""
    draws = draw_vehicles(profile, scenario, seed)
    lines = ["<routes>"]
    for route, edges in ring_routes(profile).items():
        lines.append(f'  <route id="{route}" edges="{" ".join(edges)}"/>')
    for i in range(draws.n):
        tau = (
            profile.vehicles.tau_hv_s if draws.cls[i] == HV else profile.vehicles.tau_av_no_leader_s
        )
        lines.append(
            f'  <vType id="t{i}" vClass="passenger" carFollowModel="IDM" laneChangeModel="LC2013" '
            f'length="{profile.vehicles.length_m}" accel="{profile.vehicles.accel_mps2}" '
            f'decel="{profile.vehicles.decel_mps2}" speedFactor="1" speedDev="0" '
            f'tau="{tau}" '
            f'maxSpeed="{draws.max_speed_mps[i]:.6f}"/>'
        )
    for i in range(draws.n):
        route, depart_pos = departure(profile, draws, i)
        lines.append(
            f'  <vehicle id="{vehicle_id(i)}" type="t{i}" route="{route}" depart="0" '
            f'departLane="{int(draws.depart_lane[i])}" departPos="{depart_pos}" departSpeed="0"/>'
        )
    lines.append("</routes>")
    return "\n".join(lines) + "\n"


def sumo_run(
    profile: Profile, seed: int, folder: Path, fcd: bool, scenario: str = SCENARIO
) -> tuple[float, Path | None]:
    """(wall seconds, FCD file or None) of the sumo binary running the episode on its own."""
    net, _ = write_network(profile.ring, profile.vehicles, profile.control, folder)
    routes = folder / "bench.rou.xml"
    routes.write_text(_routes_xml(profile, seed, scenario))
    out = folder / "fcd.parquet"
    cmd = [
        sumo_binary("sumo"), "--net-file", str(net), "--route-files", str(routes),
        "--step-length", str(profile.sim.step_s), "--seed", str(seed),
        "--end", str(profile.sim.sim_s), "--time-to-teleport", "-1",
        "--no-step-log", "true", "--no-warnings", "true",
    ]  # fmt: skip
    if fcd:
        cmd += ["--fcd-output", str(out)]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t0, out if fcd else None


def collector_figures() -> list[dict]:
    profile = load_profile("paper").with_overrides(scenarios=(SCENARIO,))
    seed = eval_seed(profile, 0)
    collector, sumo_fcd, sumo_bare = [], [], []
    with tempfile.TemporaryDirectory(prefix="ringlake-bench-") as tmp:
        folder = Path(tmp)
        for r in range(REPEATS):
            lake = folder / f"lake{r}"
            t0 = time.perf_counter()
            result = evaluation_episode(profile, lake, "bench", "baseline", SCENARIO, 0)
            collector.append(time.perf_counter() - t0)
            rows = result["rows"]
            steps_bytes = (
                episode_file(lake, "steps", "bench", "baseline", SCENARIO, 0).stat().st_size
            )
            wall, fcd_file = sumo_run(profile, seed, folder, fcd=True)
            sumo_fcd.append(wall)
            sumo_bare.append(sumo_run(profile, seed, folder, fcd=False)[0])
        fcd_rows = pq.ParquetFile(fcd_file).metadata.num_rows
        fcd_bytes = fcd_file.stat().st_size
    collector_rate = rows / statistics.median(collector)
    fcd_rate = fcd_rows / statistics.median(sumo_fcd)
    bare_rate = fcd_rows / statistics.median(sumo_bare)
    lake_bpr, fcd_bpr = steps_bytes / rows, fcd_bytes / fcd_rows
    return [
        figure("collector_steps_per_s", collector_rate, "veh-steps/s", fcd_rate, "-"),
        figure("sumo_fcd_parquet_steps_per_s", fcd_rate, "veh-steps/s", bare_rate, "-"),
        figure("collector_vs_sumo_fcd", collector_rate / fcd_rate, "ratio", 1.0, ">= 0.8"),
        figure("collector_vs_bare_sumo", collector_rate / bare_rate, "ratio", 1.0, "-"),
        figure("lake_bytes_per_row", lake_bpr, "B/row", fcd_bpr, "-"),
        figure("bytes_per_row_vs_sumo_fcd", lake_bpr / fcd_bpr, "ratio", 1.0, "<= 0.5"),
    ]


def main() -> None:
    figures = collector_figures()
    print_figures(figures)
    record_figures(figures)


if __name__ == "__main__":
    main()
