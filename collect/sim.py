"""One episode on the ring, in-process through libsumo, streamed as Arrow record batches.

Per step the loop reads every vehicle's position, speed, lane and odometer, finds each
vehicle's leader by sorting the ring lane by lane (no per-vehicle leader queries), sets each
AV's desired headway from its leader's class, lets an optional controller choose AV lane
changes, and appends one row per vehicle to a preallocated buffer that becomes one record
batch (one Parquet row group) when full, so memory does not grow with episode length.
"""

from __future__ import annotations

import contextlib
import io
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import pyarrow as pa

from collect.network import build_network, edge_ids
from collect.profile import Profile
from collect.scenario import AV, Draws
from lake.schema import CLASSES, STEPS, VEHICLES

ACTION_KEEP, ACTION_LEFT, ACTION_RIGHT = 0, 1, 2


class SimulationError(RuntimeError):
    """An episode that cannot be run as specified (vehicles not inserted, teleports, arrivals)."""


@dataclass
class StepState:
    """The ring after one step, for controllers and observers: arrays indexed by vehicle index."""

    t: float
    ids: list[str]
    cls: np.ndarray  # int8 codes of lake.schema.CLASSES
    lane: np.ndarray  # int8, 0 = rightmost
    pos_m: np.ndarray  # float64 along the ring, front bumper
    x_m: np.ndarray
    y_m: np.ndarray
    speed_mps: np.ndarray
    leader: np.ndarray  # int32, -1 where the vehicle is alone in its lane
    gap_m: np.ndarray  # bumper-to-bumper, NaN without leader
    tau_s: np.ndarray  # desired headway set this step (in force for the next step)
    lane_change: np.ndarray  # int8: +1 left, -1 right, 0 none, completed in the step just done


class Controller(Protocol):
    """Chooses lane changes for the AVs it controls (the DQN); the baseline has none.

    From the end of the loading period on, its `agents` (vehicle indices) make no lane change of
    their own (their LC2013 decisions are off, SUMO's safety checks stay on) and change lane
    only when `act` says so.
    """

    agents: np.ndarray

    def act(self, state: StepState) -> tuple[np.ndarray, np.ndarray]:
        """(action int8, reward float32) per vehicle index; -1 / NaN where no decision is made."""
        ...


def ring_leaders(
    lane: np.ndarray, pos_m: np.ndarray, length_m: float, ring_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Same-lane leader of every vehicle on a ring, and the bumper-to-bumper gap to it [m].

    The leader is the next vehicle ahead in the same lane, wrapping around the ring; a vehicle
    alone in its lane has none (-1, NaN).
    """
    n = len(lane)
    order = np.lexsort((pos_m, lane))
    lane_sorted = lane[order]
    nxt = np.roll(order, -1)
    # the last vehicle of each lane group is followed (around the ring) by the first of its group
    starts = np.flatnonzero(np.r_[True, lane_sorted[1:] != lane_sorted[:-1]])
    ends = np.r_[starts[1:], n] - 1
    nxt[ends] = order[starts]
    leader = np.empty(n, dtype=np.int32)
    leader[order] = nxt
    gap = (pos_m[leader] - pos_m) % ring_m - length_m
    alone = leader == np.arange(n)
    leader[alone] = -1
    gap[alone] = np.nan
    return leader, gap


def desired_tau(cls: np.ndarray, leader: np.ndarray, profile: Profile) -> np.ndarray:
    """Type-sensitive desired headway per vehicle [s]: HVs always tau_hv; AVs by leader class."""
    v = profile.vehicles
    leader_cls = np.where(leader >= 0, cls[np.maximum(leader, 0)], -1)
    av_tau = np.where(
        leader_cls == AV,
        v.tau_av_behind_av_s,
        np.where(leader_cls < 0, v.tau_av_no_leader_s, v.tau_av_behind_hv_s),
    )
    return np.where(cls == AV, av_tau, v.tau_hv_s)


class _StepBuffer:
    """Preallocated columns for a whole number of steps; emptied into one record batch."""

    def __init__(self, n_vehicles: int, steps: int, episode: int, cls: np.ndarray) -> None:
        self.n, self.steps, self.episode = n_vehicles, steps, episode
        rows = n_vehicles * steps
        self.t = np.empty(rows, np.float32)
        self.lane = np.empty(rows, np.int8)
        self.pos = np.empty(rows, np.float32)
        self.x = np.empty(rows, np.float32)
        self.y = np.empty(rows, np.float32)
        self.speed = np.empty(rows, np.float32)
        self.leader = np.empty(rows, np.int32)
        self.gap = np.empty(rows, np.float32)
        self.tau = np.empty(rows, np.float32)
        self.lane_change = np.empty(rows, np.int8)
        self.action = np.empty(rows, np.int8)
        self.reward = np.empty(rows, np.float32)
        self._veh = np.tile(np.arange(n_vehicles, dtype=np.int32), steps)
        self._cls = np.tile(cls, steps)
        self._dictionary = pa.array(CLASSES)
        self.used = 0

    @property
    def full(self) -> bool:
        return self.used == self.steps

    def append(self, s: StepState, action: np.ndarray | None, reward: np.ndarray | None) -> None:
        a, b = self.used * self.n, (self.used + 1) * self.n
        self.t[a:b] = s.t
        self.lane[a:b] = s.lane
        self.pos[a:b] = s.pos_m
        self.x[a:b] = s.x_m
        self.y[a:b] = s.y_m
        self.speed[a:b] = s.speed_mps
        self.leader[a:b] = s.leader
        self.gap[a:b] = s.gap_m
        self.tau[a:b] = s.tau_s
        self.lane_change[a:b] = s.lane_change
        self.action[a:b] = -1 if action is None else action
        self.reward[a:b] = np.nan if reward is None else reward
        self.used += 1

    def take(self) -> pa.RecordBatch:
        rows = self.used * self.n
        leader = self.leader[:rows]
        action = self.action[:rows]
        reward = self.reward[:rows]
        no_action = action < 0
        columns = [
            pa.array(np.full(rows, self.episode, np.int32)),
            pa.array(self.t[:rows]),
            pa.array(self._veh[:rows]),
            pa.DictionaryArray.from_arrays(pa.array(self._cls[:rows]), self._dictionary),
            pa.array(self.lane[:rows]),
            pa.array(self.pos[:rows]),
            pa.array(self.x[:rows]),
            pa.array(self.y[:rows]),
            pa.array(self.speed[:rows]),
            pa.array(leader, mask=leader < 0),
            pa.array(self.gap[:rows], mask=leader < 0),
            pa.array(self.tau[:rows]),
            pa.array(self.lane_change[:rows]),
            pa.array(action, mask=no_action) if not no_action.all() else pa.nulls(rows, pa.int8()),
            pa.array(reward, mask=np.isnan(reward))
            if not no_action.all()
            else pa.nulls(rows, pa.float32()),
        ]
        self.used = 0
        return pa.RecordBatch.from_arrays(columns, schema=STEPS)


@dataclass(frozen=True)
class EpisodeStats:
    rows: int
    lane_changes: int
    wall_s: float
    sumo_s: float  # stepping SUMO, reading vehicles, setting headways and lane changes
    control_s: float  # the controller's decisions (states, network, learning)
    write_s: float  # filling the buffer, building record batches, writing the lake


def sumo_args(profile: Profile, seed: int, extra: tuple[str, ...] = ()) -> list[str]:
    net, vtypes = build_network(profile.ring, profile.vehicles)
    return [
        "sumo",
        "--net-file", str(net),
        "--additional-files", str(vtypes),
        "--step-length", str(profile.sim.step_s),
        "--seed", str(seed),
        "--time-to-teleport", "-1",  # no teleports: a jam stays a jam
        "--collision.action", "warn",
        "--no-step-log", "true",
        "--no-warnings", "true",
        "--begin", "0",
        *extra,
    ]  # fmt: skip


def ring_routes(profile: Profile) -> dict[str, list[str]]:
    """One route per starting section, laps enough that no vehicle reaches its end."""
    ring = profile.ring
    edges = edge_ids(ring)
    top_speed = max(profile.vehicles.av_max_speed_mps[1], profile.vehicles.hv_max_speed_mps[1])
    longest_s = max(profile.episode_s("train"), profile.episode_s("eval"))
    laps = math.ceil(top_speed * longest_s / ring.length_m) + 2
    return {
        f"ring{k}": [edges[(k + j) % ring.sections] for j in range(ring.sections * laps)]
        for k in range(ring.sections)
    }


def departure(profile: Profile, draws: Draws, i: int) -> tuple[str, str]:
    """(route id, position on its first edge) of vehicle `i`'s departure."""
    section_m = profile.ring.length_m / profile.ring.sections
    section = int(draws.depart_pos_m[i] // section_m)
    return f"ring{section}", f"{draws.depart_pos_m[i] - section * section_m:.6f}"


def vehicle_id(i: int) -> str:
    return f"v{i:04d}"


def add_vehicles(profile: Profile, draws: Draws, traci) -> list[str]:
    """Add the routes and the episode's vehicles (departing at t = 0) through a TraCI-like API."""
    for route, edges in ring_routes(profile).items():
        traci.route.add(route, edges)
    ids = []
    for i in range(draws.n):
        vid = vehicle_id(i)
        route, depart_pos = departure(profile, draws, i)
        traci.vehicle.add(
            vid,
            route,
            typeID=CLASSES[draws.cls[i]],
            depart="0",
            departLane=str(int(draws.depart_lane[i])),
            departPos=depart_pos,
            departSpeed="0",
        )
        traci.vehicle.setMaxSpeed(vid, float(draws.max_speed_mps[i]))
        ids.append(vid)
    return ids


def vehicles_table(draws: Draws, ids: list[str], episode: int) -> pa.Table:
    return pa.Table.from_arrays(
        [
            pa.array(np.full(draws.n, episode, np.int32)),
            pa.array(np.arange(draws.n, dtype=np.int32)),
            pa.array(ids),
            pa.DictionaryArray.from_arrays(pa.array(draws.cls), pa.array(CLASSES)),
            pa.array(draws.max_speed_mps.astype(np.float32)),
            pa.array(draws.depart_lane),
            pa.array(draws.depart_pos_m.astype(np.float32)),
        ],
        schema=VEHICLES,
    )


def import_libsumo():
    """libsumo, imported on first use (one simulation per process), without its import-time notice.

    libsumo prints a warning when the installed pyarrow differs from the Arrow it was built
    with; its own Parquet output is not used here, and tests/test_lake.py proves that reading
    and writing Parquet beside it works.
    """
    with contextlib.redirect_stdout(io.StringIO()):
        import libsumo
    return libsumo


def run_episode(
    profile: Profile,
    draws: Draws,
    seed: int,
    episode: int,
    write: Callable[[pa.RecordBatch], None],
    controller: Controller | None = None,
    progress: Callable[[float], None] | None = None,
    observer: Callable[[StepState], None] | None = None,
    sim_s: float | None = None,
) -> tuple[EpisodeStats, list[str]]:
    """Simulate one episode of `sim_s` (default: the profile's), handing record batches to `write`.

    `observer` (tests, replays) sees every step after headways are set; `progress` gets the
    simulation time every 50 s.
    """
    libsumo = import_libsumo()
    wall0 = time.perf_counter()
    ring, sim = profile.ring, profile.sim
    libsumo.start(sumo_args(profile, seed))
    try:
        ids = add_vehicles(profile, draws, libsumo)
        n = draws.n
        vehicle = libsumo.vehicle
        # The SWIG extension's functions, not libsumo's Python wrappers around them: the wrappers
        # only forward their arguments, and that extra Python call was a third of the read cost.
        native = libsumo._libsumo
        get_pos, get_speed = native.vehicle_getPosition, native.vehicle_getSpeed
        get_lane, get_distance = native.vehicle_getLaneIndex, native.vehicle_getDistance
        set_tau = native.vehicle_setTau
        steps_per_batch = max(1, profile.lake.row_group_rows // max(n, 1))
        buffer = _StepBuffer(n, steps_per_batch, episode, draws.cls)
        tau = np.full(n, np.nan)
        is_av = draws.cls == AV
        prev_lane = draws.depart_lane.copy()
        rows = lane_changes = 0
        next_progress = 50.0
        n_steps = round((sim_s or sim.sim_s) / sim.step_s)
        set_lane_change_mode, change_lane = (
            native.vehicle_setLaneChangeMode,
            native.vehicle_changeLane,
        )
        controlling = False
        clock = time.perf_counter
        sumo_s = control_s = write_s = 0.0
        for k in range(1, n_steps + 1):
            t0 = clock()
            libsumo.simulationStep()
            t = k * sim.step_s
            if vehicle.getIDCount() < n:
                if t >= sim.loading_s:
                    missing = n - vehicle.getIDCount()
                    raise SimulationError(
                        f"{missing} of {n} vehicles could not be inserted "
                        f"by t = {sim.loading_s:g} s"
                    )
                continue  # rows start once every vehicle is on the road
            if (
                libsumo.simulation.getStartingTeleportNumber()
                or libsumo.simulation.getArrivedNumber()
            ):
                raise SimulationError(f"a vehicle teleported or left the ring at t = {t:g} s")
            xy = np.array(list(map(get_pos, ids)))
            lane = np.fromiter(map(get_lane, ids), np.int8, n)
            pos = (
                draws.depart_pos_m + np.fromiter(map(get_distance, ids), np.float64, n)
            ) % ring.length_m
            leader, gap = ring_leaders(lane, pos, profile.vehicles.length_m, ring.length_m)
            new_tau = desired_tau(draws.cls, leader, profile)
            for i in np.flatnonzero(is_av & (new_tau != tau)):
                set_tau(ids[i], float(new_tau[i]))
            tau = new_tau
            state = StepState(
                t=t,
                ids=ids,
                cls=draws.cls,
                lane=lane,
                pos_m=pos,
                x_m=xy[:, 0],
                y_m=xy[:, 1],
                speed_mps=np.fromiter(map(get_speed, ids), np.float64, n),
                leader=leader,
                gap_m=gap,
                tau_s=tau,
                lane_change=(lane - prev_lane).astype(np.int8),
            )
            prev_lane = lane
            action = reward = None
            t1 = clock()
            sumo_s += t1 - t0
            if controller is not None and t >= sim.loading_s:
                if not controlling:  # control starts after the loading period
                    for i in controller.agents:
                        set_lane_change_mode(ids[i], profile.dqn.lane_change_mode)
                    controlling = True
                action, reward = controller.act(state)
                # A request lasting half a step is tried in the coming step only: one lasting a
                # whole step stays pending into the next, and a blocked change would then be
                # carried out one step late, after the AV had already chosen to keep its lane.
                for i in np.flatnonzero(action == ACTION_LEFT):
                    change_lane(ids[i], int(lane[i]) + 1, 0.5 * sim.step_s)
                for i in np.flatnonzero(action == ACTION_RIGHT):
                    change_lane(ids[i], int(lane[i]) - 1, 0.5 * sim.step_s)
            t2 = clock()
            control_s += t2 - t1
            if observer is not None:
                observer(state)
            t2 = clock()
            buffer.append(state, action, reward)
            lane_changes += int(np.count_nonzero(state.lane_change))
            if buffer.full:
                rows += buffer.used * n
                write(buffer.take())
            write_s += clock() - t2
            if progress is not None and t >= next_progress:
                progress(t)
                next_progress += 50.0
        if buffer.used:
            rows += buffer.used * n
            write(buffer.take())
    finally:
        libsumo.close()
    stats = EpisodeStats(
        rows=rows,
        lane_changes=lane_changes,
        wall_s=time.perf_counter() - wall0,
        sumo_s=sumo_s,
        control_s=control_s,
        write_s=write_s,
    )
    return stats, ids
