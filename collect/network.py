"""The ring road, generated with SUMO's netconvert from nodes and edges computed here.

The ring is a circle split into `sections` edges of equal length (the paper's measurement
sections), each with `lanes` lanes (lane 0 the rightmost, i.e. outermost, as vehicles drive
counter-clockwise). Edge lengths are set explicitly so that every lane measures exactly
length/sections whatever its radius, and junctions have no internal lanes, so the ring is
exactly `length_m` around in every lane.
"""

from __future__ import annotations

import functools
import math
import subprocess
import tempfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

from collect.profile import Ring, Vehicles

SHAPE_POINTS = 32  # polyline points per edge: enough that x, y lie within ~1 cm of the arc


def sumo_binary(name: str) -> str:
    """Path of a SUMO program (sumo, netconvert) from the eclipse-sumo package."""
    import sumo  # the eclipse-sumo wheel; imported here so that importing collect needs no SUMO

    return str(Path(sumo.SUMO_HOME) / "bin" / name)


def edge_ids(ring: Ring) -> list[str]:
    return [f"s{i}" for i in range(ring.sections)]


def _nodes_and_edges(ring: Ring) -> tuple[str, str]:
    radius = ring.length_m / (2 * math.pi)
    n = ring.sections
    nodes = ["<nodes>"]
    for i in range(n):
        a = 2 * math.pi * i / n
        nodes.append(
            f'  <node id="n{i}" x="{radius * math.cos(a):.4f}" y="{radius * math.sin(a):.4f}" '
            'type="priority"/>'
        )
    nodes.append("</nodes>")
    edges = ["<edges>"]
    for i, edge in enumerate(edge_ids(ring)):
        a0, a1 = 2 * math.pi * i / n, 2 * math.pi * (i + 1) / n
        points = [a0 + (a1 - a0) * k / SHAPE_POINTS for k in range(SHAPE_POINTS + 1)]
        shape = " ".join(f"{radius * math.cos(a):.4f},{radius * math.sin(a):.4f}" for a in points)
        edges.append(
            f'  <edge id="{edge}" from="n{i}" to="n{(i + 1) % n}" numLanes="{ring.lanes}" '
            f'speed="{ring.speed_limit_mps}" length="{ring.length_m / n}" shape="{shape}"/>'
        )
    edges.append("</edges>")
    return "\n".join(nodes) + "\n", "\n".join(edges) + "\n"


def vtypes_xml(vehicles: Vehicles) -> str:
    """The two vehicle types: IDM car following, LC2013 lane changing, no speed factor spread."""

    def vtype(type_id: str, tau: float, max_speed: float) -> str:
        attrs = {
            "id": type_id,
            "length": vehicles.length_m,
            "minGap": vehicles.min_gap_m,
            "accel": vehicles.accel_mps2,
            "decel": vehicles.decel_mps2,
            "tau": tau,
            "maxSpeed": max_speed,
            "speedFactor": 1.0,
            "speedDev": 0.0,
            "carFollowModel": "IDM",
            "laneChangeModel": "LC2013",
        }
        return "  <vType " + " ".join(f"{k}={quoteattr(str(v))}" for k, v in attrs.items()) + "/>"

    return "\n".join(
        [
            "<additional>",
            vtype("HV", vehicles.tau_hv_s, vehicles.hv_max_speed_mps[1]),
            vtype("AV", vehicles.tau_av_no_leader_s, vehicles.av_max_speed_mps[1]),
            "</additional>",
            "",
        ]
    )


@functools.lru_cache(maxsize=8)
def build_network(ring: Ring, vehicles: Vehicles) -> tuple[Path, Path]:
    """(network file, vehicle-type file), generated once per process in a temporary folder."""
    folder = Path(tempfile.mkdtemp(prefix="ringlake-net-"))
    nodes, edges = _nodes_and_edges(ring)
    (folder / "ring.nod.xml").write_text(nodes)
    (folder / "ring.edg.xml").write_text(edges)
    net = folder / "ring.net.xml"
    subprocess.run(
        [
            sumo_binary("netconvert"),
            "--node-files", str(folder / "ring.nod.xml"),
            "--edge-files", str(folder / "ring.edg.xml"),
            "--output-file", str(net),
            "--no-internal-links", "true",
            "--no-turnarounds", "true",
            "--offset.disable-normalization", "true",
            "--no-warnings", "true",
        ],
        check=True,
        capture_output=True,
        text=True,
    )  # fmt: skip
    vtypes = folder / "vtypes.add.xml"
    vtypes.write_text(vtypes_xml(vehicles))
    return net, vtypes
