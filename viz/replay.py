"""Rerun replays: one committed episode as an `.rrd` recording, laid out to read.

The ring's lanes are static line strips; every vehicle is instance `veh` of the entity
`ring/vehicles`, whose positions (SUMO network coordinates, as in the lake) are sent in bulk
over the `sim_time` timeline, AVs red and HVs green as in the paper's SUMO screenshots. Lane
changes are marked where they happened, platoon members are ringed, and the metric series
(class mean speeds, and the spatial organisation M_t with its parts H_t and B_t) share the
timeline, so scrubbing time
shows the traffic and the metrics together. The metrics come from the catalog's SQL relations;
one that is not installed yet is listed as pending in the recording's legend. For an
evaluation episode, each AV's Q-values (from the checkpoint the episode ran with, on states
rebuilt from the lake: `viz.qvalues`) are series of their own, every AV's point carries them in
its label, and an arrow shows each left or right decision where it was taken.

Every colour is chosen to read on both of the viewer's themes (dark and light): no white or
black series, and the legend names each colour.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import duckdb
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from viz.qvalues import ACTIONS, QValues, episode_checkpoint, q_values
from viz.ring import Lane, lane_centre_lines, run_network
from viz.sources import Missing

TIMELINE = "sim_time"
APP_ID = "ringlake"

# Colours that read on the dark and on the light viewer theme alike (mid-luminance, saturated).
AV_RGB = (214, 39, 40)  # red, as in the paper's SUMO screenshots
HV_RGB = (44, 160, 44)  # green
PLATOON_RGB = (230, 160, 0)  # amber
LANE_RGB = (120, 120, 120)  # mid grey
LANE_CHANGE_RGB = {1: (31, 140, 255), -1: (150, 90, 230)}  # left blue, right violet
KEEP_RGB = (120, 120, 120)  # the Q-value of keeping the lane: grey like the lanes
ACTION_RGB = {0: KEEP_RGB, 1: LANE_CHANGE_RGB[1], 2: LANE_CHANGE_RGB[-1]}  # DQN action codes
VEHICLE_RADIUS_M = 2.0  # about a 5 m car seen from above
PLATOON_RADIUS_M = 3.2
LANE_CHANGE_RADIUS_M = 4.0
LANE_CHANGE_MARK_S = 3.0  # how long a lane change stays marked where it happened [s]

# The paper's spatial organisation metric and its parts, as series name -> `spatial_org` column
# (the relation joins `platoons` and `hellinger`; the paper's default parameters throughout).
SPATIAL_ORG = "spatial_org"
ORGANISATION = {
    "M": ("m", "spatial organisation M_t = a1 B_t + a2 H_t"),
    "H": ("h2", "2-D Hellinger distance H_t between AVs and HVs (3 lanes x 10 cells)"),
    "B": ("b", "platooning benefit B_t = Pe - Ps"),
}
ORGANISATION_RGB = {"M": (220, 50, 140), "H": (31, 140, 255), "B": PLATOON_RGB}
ORGANISATION_COLOUR_NAMES = {"M": "magenta", "H": "blue", "B": "amber"}
# Per-vehicle platoon membership, for the ring highlight: `platoons` itself is per time step.
PLATOON_MEMBERS = "platoon_members"


@dataclass(frozen=True)
class EpisodeKey:
    run: str
    phase: str
    scenario: str
    episode: int

    def params(self) -> list:
        return [self.run, self.phase, self.scenario, self.episode]

    def __str__(self) -> str:
        return f"{self.run}/{self.phase}/{self.scenario}/episode {self.episode}"

    def slug(self) -> str:
        """A name safe in file names and recording ids."""
        return f"{self.run}-{self.phase}-{self.scenario}-{self.episode:05d}"


@dataclass
class ReplaySummary:
    path: Path
    vehicles: int
    steps: int
    t_range_s: tuple[float, float]
    wall_s: float
    pending: list[Missing] = field(default_factory=list)
    q_agreement: float | None = None  # greedy of the rebuilt Q-values = recorded action


_KEY_FILTER = "run = ? and phase = ? and scenario = ? and episode = ?"


def episode_steps(con: duckdb.DuckDBPyConnection, key: EpisodeKey) -> dict[str, np.ndarray]:
    """The episode's vehicle-timesteps as numpy columns, ordered by (veh, t)."""
    cols = con.execute(
        "select veh, cls = 'AV' as is_av, t, x_m, y_m, lane_change from steps "
        f"where {_KEY_FILTER} order by veh, t",
        key.params(),
    ).fetchnumpy()
    if len(cols["veh"]) == 0:
        raise LookupError(f"{key}: no such committed episode; {available(con, key.run)}")
    return {k: np.asarray(v) for k, v in cols.items()}


def available(con: duckdb.DuckDBPyConnection, run: str) -> str:
    """A one-line list of the run's committed (phase, scenario, episodes)."""
    rows = con.execute(
        "select phase, scenario, min(episode), max(episode), count(*) from episodes "
        "where run = ? group by all order by all",
        [run],
    ).fetchall()
    if not rows:
        return f"run {run!r} has no committed episodes"
    parts = [f"{p} {s} episodes {lo}..{hi} ({n})" for p, s, lo, hi, n in rows]
    return "committed: " + "; ".join(parts)


def class_speeds(con: duckdb.DuckDBPyConnection, key: EpisodeKey) -> dict[str, np.ndarray]:
    """Mean speed per class per step [m/s]: columns t, cls, speed_mps."""
    return con.execute(
        "select t, cls, avg(speed_mps) as speed_mps from steps "
        f"where {_KEY_FILTER} group by t, cls order by cls, t",
        key.params(),
    ).fetchnumpy()


def organisation_series(
    con: duckdb.DuckDBPyConnection, key: EpisodeKey
) -> dict[str, np.ndarray] | Missing:
    """Per step t and the `ORGANISATION` columns of `spatial_org()`, for one episode."""
    columns = ", ".join(column for column, _ in ORGANISATION.values())
    cols = con.execute(
        f"select t, {columns} from {SPATIAL_ORG}() where {_KEY_FILTER} order by t", key.params()
    ).fetchnumpy()
    if len(cols["t"]) == 0:
        return Missing(SPATIAL_ORG, f"no rows for {key}")
    return {k: np.asarray(v) for k, v in cols.items()}


def platoon_members(
    con: duckdb.DuckDBPyConnection, key: EpisodeKey
) -> tuple[np.ndarray, np.ndarray] | Missing:
    """(t, veh) of every AV in a platoon, from the per-vehicle platoon relation."""
    cols = con.execute(
        f"select t, veh from {PLATOON_MEMBERS}() where {_KEY_FILTER} order by t, veh",
        key.params(),
    ).fetchnumpy()
    return np.asarray(cols["t"]), np.asarray(cols["veh"])


def blueprint(q_vehicle: int | None = None) -> rrb.Blueprint:
    """Ring view above (with the legend beside it), the metric series below; with `q_vehicle`,
    that AV's Q-values beside them (any other AV: change the view's origin to `/q/<veh>`)."""
    # the series show the whole episode, with the time cursor moving over them
    whole = rrb.TimeRange(
        start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite()
    )
    whole_episode = {
        "time_ranges": rrb.VisibleTimeRange(TIMELINE, range=whole),
        "axis_x": rrb.TimeAxis(view_range=whole),
    }
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                rrb.Spatial2DView(name="ring", origin="/", contents=["/ring/**"]),
                rrb.TextDocumentView(name="legend", origin="/legend"),
                column_shares=[4, 1],
            ),
            rrb.Horizontal(
                rrb.TimeSeriesView(
                    name="class mean speed [m/s]",
                    origin="/metrics/speed",
                    **whole_episode,
                ),
                rrb.TimeSeriesView(
                    name="spatial organisation",
                    origin="/metrics/organisation",
                    axis_y=rrb.ScalarAxis(range=(0.0, 1.5)),
                    **whole_episode,
                ),
                *(
                    []
                    if q_vehicle is None
                    else [
                        rrb.TimeSeriesView(
                            name=f"Q-values of AV {q_vehicle}",
                            origin=f"/q/{q_vehicle}",
                            **whole_episode,
                        )
                    ]
                ),
            ),
            row_shares=[3, 2],
        ),
        rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
        collapse_panels=True,
    )


def _log_ring(rec: rr.RecordingStream, lanes: list[Lane]) -> None:
    # Rerun's 2-D views draw y downwards; SUMO's y points up. Mirroring the `ring` frame keeps
    # every logged position exactly the lake's while the ring reads counter-clockwise on screen.
    rec.log("ring", rr.Transform3D(mat3x3=[[1, 0, 0], [0, -1, 0], [0, 0, 1]]), static=True)
    rec.log(
        "ring/lanes",
        rr.LineStrips2D(
            [lane.points for lane in lanes],
            radii=[0.45 * lane.width_m for lane in lanes],
            colors=[LANE_RGB] * len(lanes),
            labels=[f"lane {lane.index}" for lane in lanes],
            show_labels=False,
            draw_order=0.0,
        ),
        static=True,
    )


def _q_labels(qv: QValues) -> dict[tuple[float, int], str]:
    """(t, veh) -> label of the AV's decision: "AV 7: keep 26.52 | left 26.59 | right - -> left"."""

    def value(x: float) -> str:
        return "-" if np.isnan(x) else f"{x:.2f}"

    return {
        (float(t), int(v)): f"AV {int(v)}: "
        + " | ".join(f"{name} {value(x)}" for name, x in zip(ACTIONS, row, strict=True))
        + f" -> {ACTIONS[g]}"
        for t, v, row, g in zip(qv.t, qv.veh, qv.q, qv.greedy, strict=True)
    }


def _send_vehicles(
    rec: rr.RecordingStream, steps: dict[str, np.ndarray], qv: QValues | None = None
) -> int:
    """Every vehicle as one instance of the entity `ring/vehicles` (instance index = `veh`),
    all steps in one bulk `send_columns`; returns the number of vehicles.

    One entity for all vehicles, not one per vehicle: Rerun's web viewer drew many of 75
    per-vehicle entities metres off their lanes, although every logged position is on its
    lane's centre line, while the same positions as instances of one entity draw on the lanes
    (docs/replay.md says how this was found).
    """
    order = np.lexsort((steps["veh"], steps["t"]))  # by step, then vehicle: instance = veh
    veh, t = steps["veh"][order], steps["t"][order]
    times, counts = np.unique(t, return_counts=True)
    vehicles = np.unique(veh)
    if not (counts == len(vehicles)).all() or not (veh[: len(vehicles)] == vehicles).all():
        raise ValueError("an episode's steps must hold every vehicle at every step")
    is_av = steps["is_av"][order][: len(vehicles)]
    names = [f"{'AV' if av else 'HV'} {int(v)}" for v, av in zip(vehicles, is_av, strict=True)]
    rec.log(
        "ring/vehicles",
        rr.Points2D.from_fields(
            colors=[AV_RGB if av else HV_RGB for av in is_av],
            radii=[VEHICLE_RADIUS_M],
            labels=names,
            show_labels=False,
            draw_order=30.0,
        ),
        static=True,
    )
    columns = {"positions": np.column_stack([steps["x_m"][order], steps["y_m"][order]])}
    if qv is not None:  # at each decision, an AV's label says what the network saw
        labels = _q_labels(qv)
        columns["labels"] = [
            labels.get((float(tt), int(v)), names[i % len(names)])
            for i, (tt, v) in enumerate(zip(t, veh, strict=True))
        ]
    rec.send_columns(
        "ring/vehicles",
        indexes=[rr.TimeColumn(TIMELINE, duration=times.astype(np.float64))],
        columns=rr.Points2D.columns(**columns).partition(counts),
    )
    return len(vehicles)


def _send_marks(
    rec: rr.RecordingStream,
    path: str,
    times: np.ndarray,
    mark_t: np.ndarray,
    positions: np.ndarray,
    colors: np.ndarray,
    hold_s: float,
) -> None:
    """At each of `times`, the marks whose time lies in (t - hold_s, t]; none is an empty batch."""
    order = np.argsort(mark_t, kind="stable")
    mark_t, positions, colors = mark_t[order], positions[order], colors[order]
    lo = np.searchsorted(mark_t, times - hold_s, side="right")
    hi = np.searchsorted(mark_t, times, side="right")
    lengths = hi - lo
    index = np.concatenate([np.arange(a, b) for a, b in zip(lo, hi, strict=True)] or [[]])
    index = index.astype(np.int64)
    rec.send_columns(
        path,
        indexes=[rr.TimeColumn(TIMELINE, duration=times.astype(np.float64))],
        columns=rr.Points2D.columns(
            positions=positions[index].reshape(-1, 2), colors=colors[index]
        ).partition(lengths),
    )


def _send_lane_changes(rec: rr.RecordingStream, steps: dict[str, np.ndarray]) -> int:
    changed = steps["lane_change"] != 0
    times = np.unique(steps["t"])
    direction = steps["lane_change"][changed]
    colors = np.array([LANE_CHANGE_RGB[int(d)] for d in direction], dtype=np.uint8).reshape(-1, 3)
    rec.log(
        "ring/lane_changes",
        rr.Points2D.from_fields(radii=[LANE_CHANGE_RADIUS_M], draw_order=10.0),
        static=True,
    )
    xy = np.column_stack([steps["x_m"][changed], steps["y_m"][changed]])
    _send_marks(
        rec, "ring/lane_changes", times, steps["t"][changed], xy, colors, LANE_CHANGE_MARK_S
    )
    return int(changed.sum())


def _send_platoons(
    rec: rr.RecordingStream, steps: dict[str, np.ndarray], members: tuple[np.ndarray, np.ndarray]
) -> None:
    """Ring every platoon member (a halo under its point) at the steps it is in a platoon."""
    t, veh = members
    times = np.unique(steps["t"])
    vehicles = np.unique(steps["veh"])

    def row_key(v: np.ndarray, s: np.ndarray) -> np.ndarray:
        return np.searchsorted(vehicles, v) * len(times) + np.searchsorted(times, s)

    # `steps` is ordered by (veh, t), so its keys are sorted: a member's row is a binary search
    keys = row_key(steps["veh"], steps["t"])
    row = np.searchsorted(keys, row_key(veh, t)).clip(max=len(keys) - 1)
    found = keys[row] == row_key(veh, t)
    row, t = row[found], t[found]
    xy = np.column_stack([steps["x_m"][row], steps["y_m"][row]])
    colors = np.tile(np.array(PLATOON_RGB, dtype=np.uint8), (len(row), 1))
    rec.log(
        "ring/platoons",
        rr.Points2D.from_fields(radii=[PLATOON_RADIUS_M], draw_order=20.0),
        static=True,
    )
    # a mark held for less than one step shows exactly at its own step
    step_s = float(np.min(np.diff(times))) if len(times) > 1 else 1.0
    _send_marks(rec, "ring/platoons", times, t, xy, colors, 0.5 * step_s)


def _send_speeds(rec: rr.RecordingStream, con: duckdb.DuckDBPyConnection, key: EpisodeKey) -> None:
    speeds = class_speeds(con, key)
    for cls, rgb in (("AV", AV_RGB), ("HV", HV_RGB)):
        mask = speeds["cls"] == cls
        if not mask.any():
            continue
        path = f"metrics/speed/{cls}"
        rec.log(path, rr.SeriesLines(colors=[rgb], names=[f"{cls} mean speed"]), static=True)
        rec.send_columns(
            path,
            indexes=[rr.TimeColumn(TIMELINE, duration=speeds["t"][mask].astype(np.float64))],
            columns=rr.Scalars.columns(scalars=speeds["speed_mps"][mask].astype(np.float64)),
        )


def _send_organisation(
    rec: rr.RecordingStream, con: duckdb.DuckDBPyConnection, key: EpisodeKey
) -> list[Missing]:
    series = organisation_series(con, key)
    if isinstance(series, Missing):
        return [series]
    times = rr.TimeColumn(TIMELINE, duration=series["t"].astype(np.float64))
    for name, (column, _) in ORGANISATION.items():
        path = f"metrics/organisation/{name}"
        rec.log(path, rr.SeriesLines(colors=[ORGANISATION_RGB[name]], names=[name]), static=True)
        # a null (e.g. H_t with one class absent) is NaN, which the plot leaves as a gap
        values = np.ma.asarray(series[column], dtype=np.float64).filled(np.nan)
        rec.send_columns(path, indexes=[times], columns=rr.Scalars.columns(scalars=values))
    return []


def _send_q_values(
    rec: rr.RecordingStream, steps: dict[str, np.ndarray], lanes: list[Lane], qv: QValues
) -> None:
    """Each AV's Q-values as series `/q/<veh>/<action>` (NaN, a gap, where masked), and an
    arrow at every left or right decision, pointing to the lane chosen."""
    order = np.lexsort((qv.t, qv.veh))
    veh, t, q = qv.veh[order], qv.t[order], qv.q[order].astype(np.float64)
    starts = np.flatnonzero(np.r_[True, veh[1:] != veh[:-1]])
    for a, b in zip(starts, np.r_[starts[1:], len(veh)], strict=True):
        times = rr.TimeColumn(TIMELINE, duration=t[a:b])
        for code, name in enumerate(ACTIONS):
            path = f"q/{int(veh[a])}/{name}"
            series = rr.SeriesLines(colors=[ACTION_RGB[code]], names=[f"Q({name})"])
            rec.log(path, series, static=True)
            rec.send_columns(
                path, indexes=[times], columns=rr.Scalars.columns(scalars=q[a:b, code])
            )
    # Arrows from the AV towards the ring's centre (left: vehicles drive counter-clockwise, so
    # the inner lanes are on their left) or away from it (right), one lane width long.
    moves = qv.greedy != 0
    all_times = np.unique(steps["t"])
    vehicles = np.unique(steps["veh"])
    # `steps` is ordered by (veh, t): a decision's row is found by its (veh, t) key
    keys = np.searchsorted(vehicles, steps["veh"]) * len(all_times) + np.searchsorted(
        all_times, steps["t"]
    )
    wanted = np.searchsorted(vehicles, qv.veh[moves]) * len(all_times) + np.searchsorted(
        all_times, qv.t[moves]
    )
    rows = np.searchsorted(keys, wanted)
    xy = np.column_stack([steps["x_m"][rows], steps["y_m"][rows]]).astype(np.float64)
    centre = lanes[0].points[:-1].mean(axis=0)
    inward = centre - xy
    inward /= np.maximum(np.linalg.norm(inward, axis=1, keepdims=True), 1e-9)
    sign = np.where(qv.greedy[moves] == 1, 1.0, -1.0)[:, None]
    vectors = inward * sign * lanes[0].width_m
    colors = np.array([ACTION_RGB[int(g)] for g in qv.greedy[moves]], np.uint8).reshape(-1, 3)
    # qv is ordered by t, so each step's decisions are one slice
    mark_t = qv.t[moves]
    lengths = np.searchsorted(mark_t, all_times, side="right") - np.searchsorted(
        mark_t, all_times, side="left"
    )
    rec.log("ring/decisions", rr.Arrows2D.from_fields(radii=[0.6], draw_order=40.0), static=True)
    rec.send_columns(
        "ring/decisions",
        indexes=[rr.TimeColumn(TIMELINE, duration=all_times.astype(np.float64))],
        columns=rr.Arrows2D.columns(
            origins=xy.astype(np.float32), vectors=vectors.astype(np.float32), colors=colors
        ).partition(lengths),
    )


def busiest_av(qv: QValues) -> int:
    """The AV that chose to change lane most often (the lowest index on a tie, or if none did)."""
    counts = np.bincount(qv.veh[qv.greedy != 0], minlength=int(qv.veh.max()) + 1)
    return int(counts.argmax()) if counts.max(initial=0) > 0 else int(qv.veh.min())


def _legend(
    key: EpisodeKey,
    vehicles: int,
    lane_changes: int,
    pending: list[Missing],
    qv: QValues | None = None,
    q_vehicle: int | None = None,
) -> str:
    lines = [
        f"## {key.scenario}, {key.phase} episode {key.episode}",
        f"run `{key.run}`; {vehicles} vehicles, {lane_changes} lane changes.",
        "",
        "- red point: AV; green point: HV",
        "- amber ring: AV in a platoon (`platoon_members`)",
        f"- blue / violet disc: lane change to the left / right, held {LANE_CHANGE_MARK_S:g} s",
        "- series: AV mean speed red, HV mean speed green",
        *(
            f"- {name} ({ORGANISATION_COLOUR_NAMES[name]}): {what} (`{SPATIAL_ORG}.{column}`)"
            for name, (column, what) in ORGANISATION.items()
        ),
    ]
    if qv is not None:
        moves = int((qv.greedy != 0).sum())
        lines += [
            "",
            "### The DQN's decisions",
            f"Q-values of every AV at every decision, from `{qv.checkpoint}` on states rebuilt "
            f"from the lake: {len(qv.t)} decisions, {moves} of them lane changes asked for; "
            f"the greedy action of the rebuilt Q-values is the recorded one in "
            f"{100 * qv.agreement:.2f} %.",
            "- blue / violet arrow: the AV chose left / right at this step (a change SUMO then "
            "carries out if it is safe)",
            "- hover an AV: its label gives Q(keep) | Q(left) | Q(right) and the choice "
            "('-' where the action is impossible)",
            f"- the Q-value view shows AV {q_vehicle} (the one that asked most often to change "
            "lane): Q(keep) grey, Q(left) blue, Q(right) violet; set the view's origin to "
            "`/q/<veh>` for another AV",
        ]
    if pending:
        lines += ["", "### Pending (not in the lake's catalog yet)"]
        lines += [f"- `{m.relation}`: {m.why}" for m in pending]
    return "\n".join(lines) + "\n"


def write_replay(
    con: duckdb.DuckDBPyConnection, key: EpisodeKey, out: Path, lake: Path | None = None
) -> ReplaySummary:
    """Write one episode's recording to `out` (complete, by rename) and say what it holds.

    With `lake` (the root the episode's checkpoint is relative to), a DQN evaluation episode
    also gets its AVs' Q-values.
    """
    start = time.perf_counter()
    steps = episode_steps(con, key)
    lanes = lane_centre_lines(run_network(con, key.run))
    pending = []
    qv = episode_checkpoint(con, key)
    if isinstance(qv, str):
        qv = (
            q_values(con, key, lake, qv)
            if lake is not None
            else Missing("episodes.checkpoint", "the lake root is needed to load the checkpoint")
        )
    if isinstance(qv, Missing):
        pending.append(qv)
        qv = None
    q_vehicle = busiest_av(qv) if qv is not None else None
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(out.name + ".partial")
    rec = None
    try:  # an interruption leaves no partial recording
        rec = rr.RecordingStream(APP_ID, recording_id=key.slug(), send_properties=False)
        rec.save(partial, default_blueprint=blueprint(q_vehicle))
        rec.send_recording_name(str(key))
        _log_ring(rec, lanes)
        vehicles = _send_vehicles(rec, steps, qv)
        lane_changes = _send_lane_changes(rec, steps)
        members = platoon_members(con, key)
        if isinstance(members, Missing):
            pending.append(members)
        else:
            _send_platoons(rec, steps, members)
        _send_speeds(rec, con, key)
        pending += _send_organisation(rec, con, key)
        if qv is not None:
            _send_q_values(rec, steps, lanes, qv)
        rec.log(
            "legend",
            rr.TextDocument(
                _legend(key, vehicles, lane_changes, pending, qv, q_vehicle),
                media_type=rr.MediaType.MARKDOWN,
            ),
            static=True,
        )
        rec.flush()
        rec.disconnect()  # closes the file sink, which writes the footer
        os.replace(partial, out)
    except BaseException:
        if rec is not None:
            with contextlib.suppress(Exception):
                rec.disconnect()
        partial.unlink(missing_ok=True)
        raise
    t = steps["t"]
    return ReplaySummary(
        out,
        vehicles,
        len(np.unique(t)),
        (float(t.min()), float(t.max())),
        time.perf_counter() - start,
        pending,
        None if qv is None else qv.agreement,
    )


def serve(path: Path, web_port: int = 9090) -> None:
    """Host Rerun's web viewer on this machine (localhost only) with the recording loaded.

    Blocks until Ctrl-C. Rerun prints the address to open, with its gRPC proxy in the query.
    """
    rerun_cli = Path(sys.executable).with_name("rerun")  # the rerun-sdk's own viewer
    command = [str(rerun_cli) if rerun_cli.exists() else "rerun", "--serve-web"]
    command += ["--bind", "127.0.0.1", "--web-viewer-port", str(web_port), str(path)]
    try:
        result = subprocess.run(command)
    except KeyboardInterrupt:
        return
    if result.returncode != 0:
        raise RuntimeError(f"the Rerun viewer exited with status {result.returncode} (see above)")
