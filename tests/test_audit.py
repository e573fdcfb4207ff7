"""The physics audit (`collect.audit`, `ringlake audit`) on real SUMO: the ring's cut into edges
leaves LC2013's lane changes alone up to 8 edges and takes them at 32, the request bookkeeping
on hand-made steps and on empty target lanes, and the command line."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import run_cli

from collect.audit import CUTS, DIRECTION, SETTINGS, Step, Tally, baseline_tally, seek_steps, tally
from collect.profile import Profile
from collect.scenario import AV, HV
from collect.seeds import eval_seed
from collect.sim import ACTION_KEEP, ACTION_LEFT, ACTION_RIGHT, RingSim, StepState

CUT = {c.name: c for c in CUTS}


def profile(scenario: str, sim_s: float) -> Profile:
    p = Profile(name="t", scenarios=(scenario,))
    return p.with_overrides(sim=dataclasses.replace(p.sim, sim_s=sim_s))


def changes(p: Profile, scenario: str, episodes: int) -> np.ndarray:
    """Baseline lane changes (AVs and HVs) of each episode on the evaluation seeds."""
    tallies = [baseline_tally(p, scenario, eval_seed(p, e)) for e in range(episodes)]
    return np.array([t.av_changes + t.hv_changes for t in tallies])


def test_lane_changes_do_not_depend_on_the_cut_up_to_8_edges_and_vanish_at_32() -> None:
    """d25_av50 (47 vehicles, traffic fast enough to change lanes often: ~120 changes in 500 s
    of an episode after loading), 6 episodes of 600 s on 4, 8 and 32 edges.

    Tolerance: the episode-to-episode spread of the count is about 20 % (measured over 8 seeds)
    and cutting the ring differently changes the trajectory from the first lane change on, so
    the 6-episode totals of two cuts differ by about 20 %/sqrt(6) ≈ 8 % by chance; 20 % is
    2.5 of those. At 32 edges (31.25 m each) LC2013 finds no target lane that continues the
    ~20 s its speed-gain changes look for (its best-lanes lookahead covers ~9 edges): measured
    a tenth of the 4-edge count; below a quarter is asserted. A ring or vehicle parameter that
    made the cut matter (or made 32 edges harmless) fails here."""
    scenario, episodes = "d25_av50", 6
    p = profile(scenario, 600.0)
    on_4 = changes(CUT["e4"].ring(p), scenario, episodes)
    on_8 = changes(CUT["e8"].ring(p), scenario, episodes)
    on_32 = changes(CUT["e32"].ring(p), scenario, episodes)
    assert on_4.sum() > 400  # enough changes for the tolerance to mean something
    assert abs(on_8.sum() / on_4.sum() - 1) <= 0.20, (on_4, on_8)
    assert on_32.sum() < 0.25 * on_4.sum(), (on_4, on_32)


def hand_state(lane: list[int], change: list[int], speed: list[float], t: float) -> StepState:
    """A two-AV, one-HV ring state with only what `tally` reads filled in."""
    n = len(lane)
    zeros = np.zeros(n)
    return StepState(
        t=t,
        ids=[f"v{i}" for i in range(n)],
        cls=np.array([AV, AV, HV], np.int8),
        lane=np.array(lane, np.int8),
        pos_m=zeros,
        x_m=zeros,
        y_m=zeros,
        speed_mps=np.array(speed),
        leader=np.full(n, -1, np.int32),
        gap_m=np.full(n, np.nan),
        tau_s=zeros,
        lane_change=np.array(change, np.int8),
    )


class HandSim:
    """What `tally` reads of a RingSim: the profile (loading period), the AVs and the draws."""

    def __init__(self) -> None:
        self.profile = Profile(name="t", scenarios=("d25_av50",))
        self.agents = np.array([0, 1])
        self.draws = SimpleNamespace(cls=np.array([AV, AV, HV], np.int8))


def test_tally_books_each_request_with_its_verdict_and_outcome() -> None:
    """Known answer on three hand-made steps. During loading (t = 100 s) nothing counts. At
    t = 101 AV 0 asks left (offered) and changes left, AV 1 asks right (refused) and changes
    right, the HV changes on its own. At t = 102 AV 0 asks right (offered) and nothing happens,
    AV 1 asks left (refused) but moves right, which is not its request."""
    yes, no = True, False
    verdict = np.array([[yes, yes, yes], [yes, no, no]])
    steps = [
        Step(
            hand_state([0, 1, 0], [0, 0, 0], [9.0, 9.0, 9.0], 99.0),
            np.array([ACTION_LEFT, ACTION_LEFT], np.int8),
            verdict,
            hand_state([1, 2, 1], [1, 1, 1], [9.0, 9.0, 9.0], 100.0),
        ),
        Step(
            hand_state([0, 1, 0], [0, 0, 0], [0.0, 0.0, 0.0], 100.0),
            np.array([ACTION_LEFT, ACTION_RIGHT], np.int8),
            verdict,
            hand_state([1, 0, 1], [1, -1, 1], [10.0, 20.0, 6.0], 101.0),
        ),
        Step(
            hand_state([1, 0, 1], [0, 0, 0], [0.0, 0.0, 0.0], 101.0),
            np.array([ACTION_RIGHT, ACTION_LEFT], np.int8),
            verdict,
            hand_state([1, 1, 1], [0, -1, 0], [12.0, 18.0, 8.0], 102.0),
        ),
    ]
    t = tally(iter(steps), HandSim())
    assert (t.av_changes, t.hv_changes, t.av_vehicles, t.hv_vehicles) == (3, 1, 2, 1)
    assert t.changes_per_vehicle(AV) == pytest.approx(1.5, abs=1e-12)
    assert t.mean_speed_mps(AV) == pytest.approx(15.0, abs=1e-12)  # (10 + 20 + 12 + 18) / 4
    assert t.mean_speed_mps(HV) == pytest.approx(7.0, abs=1e-12)
    assert (t.requests, t.carried) == (4, 2)
    assert (t.offered, t.offered_carried) == (2, 1)
    assert (t.refused, t.refused_carried) == (2, 1)
    both = t + t
    assert (both.episodes, both.requests, both.av_vehicles) == (2, 8, 4)
    assert both.changes_per_vehicle(AV) == t.changes_per_vehicle(AV)
    assert Tally().requests == 0


def test_every_request_into_an_empty_lane_is_carried_out_under_mode_768() -> None:
    """Known answer on real SUMO: under mode 768 (SUMO checks the gaps of the target lane and
    nothing else) a seeker's request into an adjacent lane with no vehicle within 50 m ahead or
    behind is carried out in the coming step, every one (measured 57 of 57 in three 600 s
    d25_av50 episodes of seeds 1-3; couldChangeLane said yes to 48 of them, docs/physics-audit.md).
    And no AV changes lane unasked."""
    scenario = "d25_av50"
    p = SETTINGS[0].control(profile(scenario, 400.0))
    assert p.control.lane_change_mode == 768 and not p.control.mask_unsafe_changes
    into_empty = carried = 0
    for episode in range(2):
        with RingSim(p, scenario, p.sim.sim_s, controlled=True) as sim:
            for step in seek_steps(sim, eval_seed(p, episode)):
                if step.asked is None:
                    continue
                b, agents = step.before, sim.agents
                done = step.after.lane_change[agents]
                assert not (done[step.asked == ACTION_KEEP] != 0).any()
                for k in np.flatnonzero(step.asked != ACTION_KEEP):
                    i, direction = agents[k], DIRECTION[step.asked[k]]
                    apart_m = np.abs((b.pos_m - b.pos_m[i] + 500.0) % 1000.0 - 500.0)
                    if ((b.lane == b.lane[i] + direction) & (apart_m < 50.0)).any():
                        continue
                    into_empty += 1
                    carried += int(done[k] == direction)
    assert into_empty >= 15, into_empty
    assert carried == into_empty, (carried, into_empty)


def test_audit_cli_writes_the_table(tmp_path) -> None:
    out = tmp_path / "audit.md"
    args = (
        "ringlake", "audit", "--profile", "smoke", "--scenarios", "d25_av50",
        "--episodes", "1", "--sim-s", "130", "--settings", "today,mode512", "--cuts", "e8",
        "--out", str(out),
    )  # fmt: skip
    done = run_cli(*args)
    text = out.read_text()
    assert done.stdout == text
    lines = text.splitlines()
    assert lines[0] == "`" + " ".join(args) + "`"  # the command that made it
    table = [line for line in lines if line.startswith("| ")]
    header = [c.strip() for c in table[0].strip("|").split("|")]
    assert header[:5] == [
        "scenario",
        "run",
        "AV changes/veh",
        "HV changes/veh",
        "AV / HV speed m/s",
    ]
    assert header[-3:] == ["carried out %", "offered: carried out %", "refused: carried out %"]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in table[2:]]
    assert [r[1].split(":")[0] for r in rows] == [
        "baseline, 4 edges",
        "baseline, 8 edges",
        "seek today",
        "seek mode512",
    ]
    assert all(r[0] == "d25_av50" and len(r) == len(header) for r in rows)
    assert rows[0][5] == "–" and rows[1][5] != "–"  # speed against the first row, not itself
    assert rows[1][8] == "–" and rows[2][8] != "–"  # requests only where the seeker asks
    assert "runs" in done.stderr  # progress


@pytest.mark.parametrize(
    "bad",
    [
        ["--scenarios", "d25_bogus"],
        ["--episodes", "-1"],
        ["--settings", "mode9"],
        ["--sim-s", "50"],
    ],
)
def test_audit_cli_refuses_bad_input_in_one_line(tmp_path, bad: list[str]) -> None:
    out = tmp_path / "audit.md"
    done = run_cli("ringlake", "audit", "--profile", "smoke", "--out", str(out), *bad, check=False)
    assert done.returncode == 2
    assert done.stdout == ""
    assert len(done.stderr.strip().splitlines()) == 1 and done.stderr.startswith("error: ")
    assert not out.exists() and list(tmp_path.iterdir()) == []
