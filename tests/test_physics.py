"""Physics of a real short episode: headways in force, speed limits, kinematics, determinism."""

from __future__ import annotations

import dataclasses

import numpy as np
import pyarrow as pa
import pytest

from collect.profile import Profile
from collect.scenario import AV, draw_vehicles
from collect.sim import RingSim, import_libsumo, ring_leaders
from collect.steps import StepRows
from lake.writer import steps_sha256

SCENARIO = "d70_av75"


def short_profile(sim_s: float = 160.0) -> Profile:
    p = Profile(name="t", scenarios=(SCENARIO,))
    return dataclasses.replace(p, sim=dataclasses.replace(p.sim, sim_s=sim_s))


def collect_in_memory(profile: Profile, seed: int, observer=None) -> pa.Table:
    """A baseline episode's steps as a table; `observer` sees each state as SUMO has it."""
    batches: list[pa.RecordBatch] = []
    with RingSim(profile, SCENARIO, profile.sim.sim_s) as sim:
        state = sim.reset(seed)
        rows = StepRows(sim.draws.cls, 0, profile.lake.row_group_rows)
        while True:
            if observer is not None:
                observer(state)
            rows.append(state, None, None)
            if rows.full or sim.done:
                batches.append(rows.take())
            if sim.done:
                return pa.Table.from_batches(batches)
            state = sim.step(None)


def test_headway_in_force_matches_the_leader_class_sumo_reports() -> None:
    """SUMO's own leader and tau, read every step, against the type-sensitive rule."""
    profile = short_profile(120.0)
    libsumo = import_libsumo()
    mismatches: list[str] = []
    checked = 0

    def observe(state) -> None:
        nonlocal checked
        cls_of = {vid: state.cls[i] for i, vid in enumerate(state.ids)}
        for i, vid in enumerate(state.ids):
            leader = libsumo.vehicle.getLeader(vid, 1000.0)
            tau = libsumo.vehicle.getTau(vid)
            if state.cls[i] != AV:
                expected = 1.5
            elif leader is None or leader[0] == "":
                expected = 1.25
            else:
                expected = 1.0 if cls_of[leader[0]] == AV else 1.25
            checked += 1
            if abs(tau - expected) > 1e-9 or abs(state.tau_s[i] - expected) > 1e-9:
                mismatches.append(f"t={state.t} {vid}: tau {tau}, expected {expected}")

    table = collect_in_memory(profile, 3, observe)
    assert checked == table.num_rows == 130 * 120
    assert not mismatches, mismatches[:5]


def test_lake_leader_and_gap_match_sumo_getleader() -> None:
    profile = short_profile(110.0)
    libsumo = import_libsumo()
    worst = 0.0
    wrong: list[str] = []

    def observe(state) -> None:
        nonlocal worst
        for i, vid in enumerate(state.ids):
            leader = libsumo.vehicle.getLeader(vid, 1000.0)
            if leader is None or leader[0] == "" or state.leader[i] < 0:
                continue
            if state.ids[state.leader[i]] != leader[0]:
                wrong.append(f"t={state.t} {vid}: {state.ids[state.leader[i]]} vs {leader[0]}")
            # getLeader reports the gap net of the follower's minGap (2.5 m)
            worst = max(worst, abs(state.gap_m[i] - (leader[1] + 2.5)))

    collect_in_memory(profile, 5, observe)
    assert not wrong, wrong[:5]
    assert worst < 1e-6


def test_no_vehicle_exceeds_its_maximum_speed_and_positions_follow_speeds() -> None:
    profile = short_profile()
    seed = 4
    table = collect_in_memory(profile, seed).sort_by([("veh", "ascending"), ("t", "ascending")])
    draws = draw_vehicles(profile, SCENARIO, seed)
    veh = table["veh"].to_numpy()
    speed = table["speed_mps"].to_numpy()
    assert np.all(speed <= draws.max_speed_mps[veh] + 1e-4)
    assert speed.min() >= 0.0
    # SUMO's default Euler update: x(t + dt) = x(t) + v(t + dt) dt, around the ring
    pos = table["pos_m"].to_numpy().astype(np.float64)
    same = veh[1:] == veh[:-1]
    advance = (pos[1:] - pos[:-1]) % 1000.0
    assert np.abs(advance[same] - speed[1:][same] * 1.0).max() < 2e-3


def test_drawn_maximum_speed_is_what_sumo_drives_by() -> None:
    """No speed factor or speed limit changes a vehicle's drawn maximum speed."""
    profile = short_profile(105.0)
    seed = 6
    draws = draw_vehicles(profile, SCENARIO, seed)
    libsumo = import_libsumo()
    seen: list[tuple[float, float, float, float]] = []

    def observe(state) -> None:
        if state.t == 104.0:
            for i, vid in enumerate(state.ids):
                vehicle = libsumo.vehicle
                seen.append(
                    (
                        vehicle.getMaxSpeed(vid) - draws.max_speed_mps[i],
                        vehicle.getSpeedFactor(vid),
                        vehicle.getAllowedSpeed(vid) - draws.max_speed_mps[i],
                        state.speed_mps[i] - draws.max_speed_mps[i],
                    )
                )

    collect_in_memory(profile, seed, observe)
    diff = np.array(seen)
    assert len(diff) == 130
    assert np.abs(diff[:, 0]).max() < 1e-9
    assert np.all(diff[:, 1] == 1.0)
    assert diff[:, 2].min() >= 0.0
    assert diff[:, 3].max() <= 1e-9


def test_same_profile_and_seed_give_the_same_rows() -> None:
    profile = short_profile(130.0)
    a = steps_sha256([collect_in_memory(profile, 9)])
    b = steps_sha256([collect_in_memory(profile, 9)])
    c = steps_sha256([collect_in_memory(profile, 10)])
    assert a == b != c


def test_ring_leaders_on_a_hand_made_ring() -> None:
    lane = np.array([0, 0, 0, 1, 2, 2], dtype=np.int8)
    pos = np.array([10.0, 990.0, 500.0, 42.0, 100.0, 130.0])
    leader, gap = ring_leaders(lane, pos, 5.0, 1000.0)
    assert leader.tolist() == [2, 0, 1, -1, 5, 4]
    assert gap[0] == pytest.approx(485.0)  # 10 -> 500
    assert gap[1] == pytest.approx(15.0)  # 990 -> 10, across the ring's origin
    assert np.isnan(gap[3])  # alone in its lane
    assert gap[4] == pytest.approx(25.0) and gap[5] == pytest.approx(965.0)


@pytest.mark.parametrize("masked", [True, False])
def test_possible_actions_are_the_changes_sumo_carries_out(masked: bool) -> None:
    """AVs asking for a random possible change each step at d25 (where gaps open): no AV ever
    changes lane unasked. With `mask_unsafe_changes` the mask is SUMO's own safety check, so
    most chosen changes are carried out in the next step (measured 83 % over 300 s); without
    it, a change is offered wherever the lane exists and most requests are refused."""
    p = Profile(name="t", scenarios=("d25_av50",))
    p = dataclasses.replace(
        p,
        sim=dataclasses.replace(p.sim, sim_s=300.0),
        control=dataclasses.replace(p.control, mask_unsafe_changes=masked),
    )
    rng = np.random.default_rng(0)
    chosen = carried_out = 0
    with RingSim(p, "d25_av50", p.sim.sim_s, controlled=True) as sim:
        state = sim.reset(11)
        while not sim.done:
            action, asked = None, None
            if state.possible is not None:
                m = state.possible
                assert m[:, 0].all()  # keep is always possible
                a = (rng.random((len(m), 1)) > np.cumsum(m / m.sum(1, keepdims=True), 1)).sum(1)
                action = np.full(sim.draws.n, -1, np.int8)
                action[sim.agents] = a
                asked = a != 0
            state = sim.step(action)
            if asked is not None:
                changed = state.lane_change[sim.agents] != 0
                assert not (changed & ~asked).any()
                chosen += asked.sum()
                carried_out += changed.sum()
    assert chosen > 50
    if masked:
        assert carried_out / chosen >= 0.7
    else:
        assert carried_out / chosen <= 0.3
