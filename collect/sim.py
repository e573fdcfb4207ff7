"""The ring as an environment: `reset(seed) -> state`, `step(action) -> state`, over libsumo.

Per step the simulation reads every vehicle's position, speed, lane and odometer, finds each
vehicle's leader by sorting the ring lane by lane (no per-vehicle leader queries) and sets each
AV's desired headway from its leader's class; the state it returns is the ring after that step.
Actions are lane-change requests of the AVs; from the first step that carries actions on, the AVs
make no lane change of their own (their LC2013 decisions are off, SUMO's safety checks stay on).
Nothing here knows of learning or of the lake: `collect.train` runs the loops.
"""

from __future__ import annotations

import contextlib
import gc
import io
import math
import tempfile
import weakref
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from collect.child import Child
from collect.network import edge_ids, write_network
from collect.profile import Profile
from collect.scenario import AV, Draws, draw_vehicles
from lake.schema import CLASSES

ACTION_KEEP, ACTION_LEFT, ACTION_RIGHT = 0, 1, 2
N_ACTIONS = 3  # keep, left, right
NO_ACTION = -1  # the action of a vehicle that makes no decision (HVs, AVs before control)


class SimulationError(RuntimeError):
    """An episode that cannot be run as specified (vehicles not inserted, teleports, arrivals)."""


class SimulationBusy(RuntimeError):
    """A simulation started in a process whose libsumo runs another one's episode."""


BUSY = (
    "libsumo holds one simulation per process and another RingSim's episode is live in this "
    "one: close that environment first, or run each environment in a process of its own "
    "(SB3's SubprocVecEnv, SuperSuit's multiprocessing vector env, or RingEnv(process=True))"
)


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
    # bool [len(agents), 3]: the AVs' possible actions (`possible_actions`), None where the AVs
    # do not act (before the loading period ends, or in a run without control)
    possible: np.ndarray | None = None


# LC2013 state bits (libsumo.constants: LCA_UNKNOWN, LCA_BLOCKED, LCA_LEFT, LCA_RIGHT)
LCA_UNKNOWN, LCA_BLOCKED, LCA_LEFT, LCA_RIGHT = 1 << 30, 268459520, 2, 4


def could_change(states: tuple[int, int], direction: int) -> bool:
    """TraCI's `vehicle.couldChangeLane` from the one `getLaneChangeState` read it makes
    (`states`: the lane-change model's state and the state after TraCI's requests), without
    the Python wrappers around it: no change where the vehicle changed lane in the last step
    (its state no longer applies), else whether the model's state is known and not blocked."""
    state, requested = states
    side = LCA_LEFT if direction == 1 else LCA_RIGHT
    if requested & LCA_BLOCKED == 0 and requested & side:
        return False
    return state != LCA_UNKNOWN and state & LCA_BLOCKED == 0


def action_mask(lane: np.ndarray, lanes: int) -> np.ndarray:
    """Which actions the lanes allow, bool [n, 3]: no left from the leftmost, no right from 0."""
    mask = np.ones((len(lane), N_ACTIONS), dtype=bool)
    mask[:, ACTION_LEFT] = lane < lanes - 1
    mask[:, ACTION_RIGHT] = lane > 0
    return mask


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


def sumo_args(
    profile: Profile, seed: int, net: Path, vtypes: Path, extra: tuple[str, ...] = ()
) -> list[str]:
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


def import_libsumo():
    """libsumo, imported on first use (one simulation per process), without its import-time notice.

    libsumo prints a warning when the installed pyarrow differs from the Arrow it was built
    with; its own Parquet output is not used here, and tests/test_lake.py proves that reading
    and writing Parquet beside it works.
    """
    with contextlib.redirect_stdout(io.StringIO()):
        import libsumo
    return libsumo


# The RingSim whose simulation this process's libsumo holds, from `libsumo.start` in its `reset`
# to its `close` (None: libsumo holds none). A weak reference: a RingSim dropped mid-episode
# without `close` does not hold libsumo for ever, but its simulation is still loaded.
_holder: weakref.ref[RingSim] | None = None


def simulation_holder() -> RingSim | None:
    """The RingSim whose live episode this process's libsumo runs, if any: one that nothing
    references any more (dropped, perhaps in a reference cycle) is collected and is none."""
    if _holder is not None and _holder() is not None:
        gc.collect()  # only where another episode seems live: ~0.1 s with torch loaded
    return _holder() if _holder is not None else None


def _claim(sim: RingSim, libsumo) -> None:
    """Make `sim` the holder of libsumo, before it starts SUMO; refused while another is live."""
    global _holder
    if simulation_holder() is not None:
        raise SimulationBusy(BUSY)
    if _holder is not None:  # its holder was dropped mid-episode: its simulation is still loaded
        libsumo.close()
    _holder = weakref.ref(sim)


def _release(sim: RingSim) -> None:
    global _holder
    if _holder is not None and _holder() is sim:
        _holder = None


class RingSim:
    """One episode of a scenario on the ring (one SUMO per process: libsumo holds one; a second
    RingSim's `reset` while one's episode is live raises `SimulationBusy`).

    `reset(seed)` draws the vehicles, starts SUMO and steps until every vehicle is on the road;
    `step(action)` requests the AVs' lane changes (`action` per vehicle, NO_ACTION where none,
    or None before control starts) and advances one step. Both return the ring's `StepState`.
    With `controlled`, the AVs act from `sim.loading_s` on, and each state from then carries
    their possible actions (`possible_actions`).
    """

    def __init__(
        self, profile: Profile, scenario: str, sim_s: float, controlled: bool = False
    ) -> None:
        self.profile, self.scenario, self.controlled = profile, scenario, controlled
        self.n_steps = round(sim_s / profile.sim.step_s)
        self.k = 0  # steps done
        self.draws: Draws | None = None
        self.ids: list[str] = []
        self.agents = np.zeros(0, np.int64)  # the AVs, which the actions are for
        self._sumo = None

    @property
    def done(self) -> bool:
        return self.k == self.n_steps

    def reset(self, seed: int) -> StepState:
        self.close()
        profile = self.profile
        self.draws = draws = draw_vehicles(profile, self.scenario, seed)
        self.agents = np.flatnonzero(draws.cls == AV)
        libsumo = import_libsumo()
        _claim(self, libsumo)
        self._sumo = libsumo  # from here on `close` frees libsumo, whatever fails
        # SUMO reads its input files when it starts, so they need to exist only for that moment
        with tempfile.TemporaryDirectory(prefix="ringlake-net-") as tmp:
            net, vtypes = write_network(profile.ring, profile.vehicles, profile.control, Path(tmp))
            libsumo.start(sumo_args(profile, seed, net, vtypes))
        self.ids = add_vehicles(profile, draws, libsumo)
        # The SWIG extension's functions, not libsumo's Python wrappers around them: the wrappers
        # only forward their arguments, and that extra Python call was a third of the read cost.
        native = libsumo._libsumo
        self._get_pos, self._get_speed = native.vehicle_getPosition, native.vehicle_getSpeed
        self._get_lane, self._get_distance = native.vehicle_getLaneIndex, native.vehicle_getDistance
        self._set_tau, self._change_lane = native.vehicle_setTau, native.vehicle_changeLane
        self._set_mode = native.vehicle_setLaneChangeMode
        self._lane_change_state = native.vehicle_getLaneChangeState
        self._tau = np.full(draws.n, np.nan)
        self._lane = draws.depart_lane.copy()
        self._controlling = False
        self.k = 0
        loading_s = profile.sim.loading_s
        while True:  # rows start once every vehicle is on the road
            self.k += 1
            libsumo.simulationStep()
            t = self.k * profile.sim.step_s
            if libsumo.vehicle.getIDCount() == draws.n:
                return self._read(t)
            if t >= loading_s or self.done:
                missing = draws.n - libsumo.vehicle.getIDCount()
                raise SimulationError(
                    f"{missing} of {draws.n} vehicles could not be inserted by t = {loading_s:g} s"
                )

    def step(self, action: np.ndarray | None) -> StepState:
        libsumo, ids, step_s = self._sumo, self.ids, self.profile.sim.step_s
        if action is not None:
            control = self.profile.control
            if not self._controlling:  # the AVs' own lane-change decisions end here
                for i in self.agents:
                    self._set_mode(ids[i], control.lane_change_mode)
                self._controlling = True
            # A request lasting half a step (the default `control.request_s`) is tried in the
            # coming step only: one lasting a whole step stays pending into the next, and a
            # blocked change would then be carried out one step late, after the AV had already
            # chosen to keep its lane.
            lane = self._lane
            for i in np.flatnonzero(action == ACTION_LEFT):
                self._change_lane(ids[i], int(lane[i]) + 1, control.request_s)
            for i in np.flatnonzero(action == ACTION_RIGHT):
                self._change_lane(ids[i], int(lane[i]) - 1, control.request_s)
        self.k += 1
        libsumo.simulationStep()
        t = self.k * step_s
        if libsumo.vehicle.getIDCount() < len(ids):
            raise SimulationError(f"a vehicle left the ring at t = {t:g} s")
        return self._read(t)

    def _read(self, t: float) -> StepState:
        libsumo, ids, draws, ring = self._sumo, self.ids, self.draws, self.profile.ring
        n = draws.n
        if libsumo.simulation.getStartingTeleportNumber() or libsumo.simulation.getArrivedNumber():
            raise SimulationError(f"a vehicle teleported or left the ring at t = {t:g} s")
        xy = np.array(list(map(self._get_pos, ids)))
        lane = np.fromiter(map(self._get_lane, ids), np.int8, n)
        odometer = np.fromiter(map(self._get_distance, ids), np.float64, n)
        pos = (draws.depart_pos_m + odometer) % ring.length_m
        leader, gap = ring_leaders(lane, pos, self.profile.vehicles.length_m, ring.length_m)
        tau = desired_tau(draws.cls, leader, self.profile)
        for i in np.flatnonzero((draws.cls == AV) & (tau != self._tau)):
            self._set_tau(ids[i], float(tau[i]))
        self._tau = tau
        state = StepState(
            t=t,
            ids=ids,
            cls=draws.cls,
            lane=lane,
            pos_m=pos,
            x_m=xy[:, 0],
            y_m=xy[:, 1],
            speed_mps=np.fromiter(map(self._get_speed, ids), np.float64, n),
            leader=leader,
            gap_m=gap,
            tau_s=tau,
            lane_change=(lane - self._lane).astype(np.int8),
        )
        self._lane = lane
        if self.controlled and t >= self.profile.sim.loading_s:
            state.possible = self.possible_actions(lane)
        return state

    def possible_actions(self, lane: np.ndarray) -> np.ndarray:
        """The AVs' possible actions now, bool [len(agents), 3]. Keep always; left and right
        where the lane exists and, with `control.mask_unsafe_changes`, where SUMO would carry the
        change out in the coming step (`vehicle.couldChangeLane`: no other vehicle's gap
        violated), so that a chosen change happens and pays its penalty, and a refused request
        is never an action."""
        if self.profile.control.mask_unsafe_changes:
            return self.sumo_verdicts(lane)
        return action_mask(lane[self.agents], self.profile.ring.lanes)

    def sumo_verdicts(self, lane: np.ndarray) -> np.ndarray:
        """SUMO's verdict on each AV's changes now, bool [len(agents), 3], whatever the mask
        setting: keep always; left and right where the lane exists and `could_change` holds
        (`vehicle.couldChangeLane`). Read after a step, it predicts the coming step (the
        `collect.audit` checks how well)."""
        mask = action_mask(lane[self.agents], self.profile.ring.lanes)
        ids, state = self.ids, self._lane_change_state
        for column, direction in ((ACTION_LEFT, 1), (ACTION_RIGHT, -1)):
            rows = np.flatnonzero(mask[:, column])
            mask[rows, column] = [
                could_change(state(ids[self.agents[k]], direction), direction) for k in rows
            ]
        return mask

    def close(self) -> None:
        """End the episode's SUMO and free this process's libsumo for another simulation."""
        if self._sumo is not None:
            self._sumo.close()
            self._sumo = None
            _release(self)

    def __enter__(self) -> RingSim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ProcessSim:
    """A RingSim in a spawned process of its own (`collect.child.Child`), with the interface
    `collect.env.RingEnv` drives: `reset`, `step`, `close`, and the attributes it reads (`k`,
    `done`, `n_steps`, `draws`, `agents`, `ids`), copied back with each answer. The same seed
    gives the same states as in this process, hash for hash. The process starts at the first
    `reset` and is kept across episodes (`close` frees its SUMO) until `stop`.
    """

    def __init__(
        self, profile: Profile, scenario: str, sim_s: float, controlled: bool = False
    ) -> None:
        self.profile, self.scenario, self.controlled = profile, scenario, controlled
        self.n_steps = round(sim_s / profile.sim.step_s)
        self.k = 0
        self.draws: Draws | None = None
        self.ids: list[str] = []
        self.agents = np.zeros(0, np.int64)
        self._args = (profile, scenario, sim_s, controlled)
        self._child: Child | None = None
        self._ended: weakref.finalize | None = None

    @property
    def done(self) -> bool:
        return self.k == self.n_steps

    def reset(self, seed: int) -> StepState:
        if self._child is None:
            self._child = Child(_ServedSim, self._args)
            self._ended = weakref.finalize(self, self._child.stop)  # dropped: the child ends
        state, self.draws, self.agents, self.ids, self.k = self._child.call("reset", seed)
        return state

    def step(self, action: np.ndarray | None) -> StepState:
        state, self.k = self._child.call("step", action)
        return state

    def close(self) -> None:
        """End the episode's SUMO; the process stays for the next `reset`."""
        if self._child is None:
            return
        if not self._child.alive:  # it died (its error is being raised): nothing to free
            self.stop()
            return
        self._child.call("close")

    def stop(self) -> None:
        """End the process (the next `reset` starts another)."""
        if self._ended is not None:
            self._ended()  # `Child.stop`, once
        self._child = self._ended = None


class _ServedSim:
    """A ProcessSim's RingSim, in its process: each answer carries what the proxy copies."""

    def __init__(self, *args: object) -> None:
        self.sim = RingSim(*args)

    def reset(self, seed: int) -> tuple:
        sim = self.sim
        state = sim.reset(seed)
        return state, sim.draws, sim.agents, sim.ids, sim.k

    def step(self, action: np.ndarray | None) -> tuple[StepState, int]:
        return self.sim.step(action), self.sim.k

    def close(self) -> None:
        self.sim.close()
