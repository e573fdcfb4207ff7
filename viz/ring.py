"""The ring's lane centre-lines, read from the SUMO network the run was simulated on.

The collector keeps that network in the lake beside the run's record
(`runs/run=<run>/ring.net.xml`, the `runs.network_file` column), so the replay draws the lanes
the vehicles drove on, not a circle assumed here.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import duckdb
import numpy as np


@dataclass(frozen=True)
class Lane:
    index: int  # 0 = rightmost (outermost: vehicles drive counter-clockwise)
    width_m: float
    points: np.ndarray  # (n, 2) closed polyline [m], SUMO network coordinates


def run_network(con: duckdb.DuckDBPyConnection, run: str) -> Path:
    """The SUMO network file `run` was simulated on."""
    row = con.execute("select network_file from runs where run = ?", [run]).fetchone()
    if row is None or row[0] is None or not Path(row[0]).exists():
        raise LookupError(f"run {run!r} has no network file in the lake (runs/run={run}/)")
    return Path(row[0])


def lane_centre_lines(net_file: Path) -> list[Lane]:
    """Each lane of the ring as one closed polyline, edges joined in driving order."""
    import sumolib  # imported here: only replays read networks

    net = sumolib.net.readNet(str(net_file))
    edges = [min(net.getEdges(), key=lambda e: e.getID())]
    while len(edges) < len(net.getEdges()):  # follow the ring: each edge has one successor
        (following,) = edges[-1].getToNode().getOutgoing()
        edges.append(following)
    lanes = []
    for index in range(edges[0].getLaneNumber()):
        points: list[tuple[float, float]] = []
        width = 0.0
        for edge in edges:
            lane = edge.getLane(index)
            width = lane.getWidth()
            shape = lane.getShape()
            # consecutive edges share their junction point: keep it once
            points += shape[1:] if points else shape
        points.append(points[0])
        lanes.append(Lane(index, width, np.asarray(points, dtype=np.float32)))
    return lanes
