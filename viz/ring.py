"""The ring's lane centre-lines, read from the SUMO network the run was simulated on.

The network is rebuilt from the run's profile snapshot (`runs.profile`) with the collector's own
builder, so the replay draws the lanes the vehicles drove on, not a circle assumed here. This
is the one place viz uses `collect`: for geometry only, never for data.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import duckdb
import numpy as np


@dataclass(frozen=True)
class Lane:
    index: int  # 0 = rightmost (outermost: vehicles drive counter-clockwise)
    width_m: float
    points: np.ndarray  # (n, 2) closed polyline [m], SUMO network coordinates


def run_profile(con: duckdb.DuckDBPyConnection, run: str) -> dict:
    """The profile snapshot of `run` as a dict (from `runs/run=<run>/run.json`)."""
    row = con.execute("select profile from runs where run = ?", [run]).fetchone()
    if row is None:
        runs = [r for (r,) in con.execute("select run from runs order by run").fetchall()]
        raise LookupError(f"run {run!r} is not in the lake; runs: {', '.join(runs) or 'none'}")
    profile = row[0]
    return json.loads(profile) if isinstance(profile, str) else profile


def lane_centre_lines(profile: dict) -> list[Lane]:
    """Each lane of the ring as one closed polyline, edges joined in driving order."""
    # Imported here: building the network runs SUMO's netconvert, which only replays need.
    import sumolib

    from collect.network import build_network, edge_ids
    from collect.profile import Ring, Vehicles

    ring = Ring(**profile["ring"])
    vehicles = Vehicles(
        **{k: tuple(v) if isinstance(v, list) else v for k, v in profile["vehicles"].items()}
    )
    net_file, _ = build_network(ring, vehicles)
    net = sumolib.net.readNet(str(net_file))
    lanes = []
    for index in range(ring.lanes):
        points: list[tuple[float, float]] = []
        width = 0.0
        for edge in edge_ids(ring):
            lane = net.getEdge(edge).getLane(index)
            width = lane.getWidth()
            shape = lane.getShape()
            # consecutive edges share their junction point: keep it once
            points += shape[1:] if points else shape
        points.append(points[0])
        lanes.append(Lane(index, width, np.asarray(points, dtype=np.float32)))
    return lanes
