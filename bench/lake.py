"""`make bench`, lake part: what committing an episode to the Delta tables costs."""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from bench.record import figure, print_figures, record_figures
from lake import delta
from lake.schema import STEPS, VEHICLES
from lake.writer import EpisodeWriter, file_sha256, write_run


def commit_figures(episodes: int = 30) -> list[dict[str, Any]]:
    """The cost of committing an episode: its three Delta commits, against the whole commit
    (publishing the three files with fsync, then the commits) of a one-row-group episode."""
    n = 100 * 600  # an episode of 100 vehicles x 600 steps
    rng = np.random.default_rng(0)

    def column(t: pa.DataType) -> pa.Array:
        if pa.types.is_integer(t):
            return pa.array(rng.integers(0, 3, n), t)
        if pa.types.is_floating(t):
            return pa.array(rng.random(n), t)
        if pa.types.is_boolean(t):
            return pa.array(rng.random(n) < 0.5, t)
        return pa.array(["AV", "HV"] * (n // 2)).dictionary_encode().cast(t)

    columns = {f.name: column(f.type) for f in STEPS}
    batch = pa.RecordBatch.from_pydict(columns, schema=STEPS)
    vehicles = pa.Table.from_pylist(
        [{"episode": 0, "veh": 0, "veh_id": "v", "cls": "AV", "max_speed_mps": 1.0,
          "depart_lane": 0, "depart_pos_m": 0.0}], schema=VEHICLES,
    )  # fmt: skip
    record = {"seed": 0, "sim_s": 1.0, "step_s": 1.0, "n_vehicles": 100, "n_av": 50,
              "lane_changes": 0, "wall_s": 0.0}  # fmt: skip
    whole, deltas = [], []
    with tempfile.TemporaryDirectory(prefix="ringlake-bench-") as tmp:
        lake = Path(tmp)
        write_run(lake, "bench", {})
        for e in range(episodes):
            with EpisodeWriter(lake, "bench", "baseline", "s", e) as w:
                w.write_steps(batch)
                t0 = time.perf_counter()
                w.commit(vehicles, record)
                whole.append(time.perf_counter() - t0)
            # the commits alone: the same three files (hard links) into a second set of tables
            f, again = w.file, lake / "again"
            hashes = {}
            for table in ("steps", "vehicles", "episodes"):
                f.path(again, table).parent.mkdir(parents=True, exist_ok=True)
                os.link(f.path(lake, table), f.path(again, table))
                hashes[table] = file_sha256(f.path(lake, table))
            t0 = time.perf_counter()
            for table in ("steps", "vehicles", "episodes"):
                exclusive = table == "episodes"
                assert delta.commit_file(again, table, f, hashes[table], exclusive).committed
            deltas.append(time.perf_counter() - t0)
    whole_ms, delta_ms = statistics.median(whole) * 1e3, statistics.median(deltas) * 1e3
    return [
        figure("lake_commit_ms", delta_ms, "ms/episode", whole_ms, "-"),
        figure("lake_episode_publish_ms", whole_ms, "ms/episode", delta_ms, "-"),
    ]


if __name__ == "__main__":
    figures = commit_figures()
    print_figures(figures)
    record_figures(figures)
