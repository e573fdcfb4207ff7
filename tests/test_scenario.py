"""Scenario counts, seeded draws and the ring network."""

from __future__ import annotations

import numpy as np
import pytest
import sumolib

from collect.network import edge_ids, write_network
from collect.profile import Fleet, Profile, fleet_counts, vehicle_counts
from collect.scenario import AV, HV, NO_FLEET, draw_vehicles
from collect.seeds import eval_seed, train_seed

# N = round(density · 3 lanes · 1000 m / 1609.344 m), N_AV = round(N · share), halves rounded up;
# worked by hand: 25 -> 46.60, 40 -> 74.56, 55 -> 102.53, 70 -> 130.49 vehicles.
EXPECTED = {
    "d25_av25": (47, 12), "d25_av50": (47, 24), "d25_av75": (47, 35),
    "d40_av25": (75, 19), "d40_av50": (75, 38), "d40_av75": (75, 56),
    "d55_av25": (103, 26), "d55_av50": (103, 52), "d55_av75": (103, 77),
    "d70_av25": (130, 33), "d70_av50": (130, 65), "d70_av75": (130, 98),
}  # fmt: skip


@pytest.mark.parametrize("scenario", sorted(EXPECTED))
def test_vehicle_counts_of_the_twelve_scenarios(scenario: str) -> None:
    density, share = int(scenario[1:3]), int(scenario.split("_av")[1])
    assert vehicle_counts(density, share, 3, 1000.0) == EXPECTED[scenario]


def test_draws_are_in_range_and_seeded() -> None:
    profile = Profile(name="t", scenarios=("d70_av75",))
    a = draw_vehicles(profile, "d70_av75", 11)
    b = draw_vehicles(profile, "d70_av75", 11)
    c = draw_vehicles(profile, "d70_av75", 12)
    assert a.n == 130 and int((a.cls == AV).sum()) == 98
    av, hv = a.max_speed_mps[a.cls == AV], a.max_speed_mps[a.cls == HV]
    assert av.min() >= 21.0 and av.max() <= 30.0
    assert hv.min() >= 17.5 and hv.max() <= 25.0
    for field in ("cls", "max_speed_mps", "depart_lane", "depart_pos_m"):
        assert np.array_equal(getattr(a, field), getattr(b, field))
    assert not np.array_equal(a.depart_pos_m, c.depart_pos_m)
    # departures: distinct slots, every gap to the next vehicle in the lane at least minGap
    for lane in range(3):
        pos = np.sort(a.depart_pos_m[a.depart_lane == lane])
        gaps = np.diff(np.r_[pos, pos[0] + 1000.0]) - 5.0
        assert gaps.min() >= 2.5


@pytest.mark.parametrize(
    "n_av, shares, expected",
    [
        (98, (0.5, 0.5), (49, 49)),
        (3, (0.5, 0.5), (2, 1)),  # a tie: the fleet declared first
        (33, (0.25, 0.25, 0.5), (8, 8, 17)),  # 8.25, 8.25, 16.5: the largest remainder
        (100, (0.29, 0.71), (29, 71)),  # 0.29 · 100 is 29, not 28.999...
        (7, (1 / 3, 1 / 3, 1 / 3), (3, 2, 2)),
        (0, (0.5, 0.5), (0, 0)),
    ],
)
def test_fleet_counts_add_up_to_the_avs(n_av: int, shares: tuple, expected: tuple) -> None:
    assert fleet_counts(n_av, shares) == expected
    assert sum(expected) == n_av


def test_fleets_are_drawn_last_from_the_seed() -> None:
    """Fleets change nothing else of the draws; each fleet gets its count, HVs none."""
    plain = Profile(name="t", scenarios=("d70_av75",))
    fleets = (Fleet("a", 0.25), Fleet("b", 0.75, policy="keep"))
    split = Profile(name="t", scenarios=("d70_av75",), fleets=fleets)
    a, b = draw_vehicles(plain, "d70_av75", 11), draw_vehicles(split, "d70_av75", 11)
    for field in ("cls", "max_speed_mps", "depart_lane", "depart_pos_m"):
        assert np.array_equal(getattr(a, field), getattr(b, field))
    assert a.fleet_names == ("all",) and np.array_equal(a.fleet == 0, a.cls == AV)
    assert b.fleet_names == ("a", "b")
    assert np.all(b.fleet[b.cls == HV] == NO_FLEET)
    assert np.bincount(b.fleet[b.cls == AV]).tolist() == list(fleet_counts(98, (0.25, 0.75)))
    again, other = draw_vehicles(split, "d70_av75", 11), draw_vehicles(split, "d70_av75", 12)
    assert np.array_equal(b.fleet, again.fleet)
    other_avs = other.fleet[other.cls == AV]
    assert not np.array_equal(b.fleet[b.cls == AV], other_avs)  # not by vehicle index


def test_training_and_evaluation_seeds_are_disjoint() -> None:
    profile = Profile(name="t", scenarios=("d70_av75",))
    train = {train_seed(profile, e) for e in range(2000)}
    evals = {eval_seed(profile, e) for e in range(10)}
    assert len(evals) == 10 and not train & evals


def test_ring_network_is_three_lanes_of_1000_m_in_four_250_m_sections(tmp_path) -> None:
    profile = Profile(name="t", scenarios=("d70_av75",))
    net_file, _ = write_network(profile.ring, profile.vehicles, profile.control, tmp_path)
    net = sumolib.net.readNet(str(net_file))
    edges = [net.getEdge(e) for e in edge_ids(profile.ring)]
    assert len(net.getEdges()) == 4
    for edge in edges:
        assert edge.getLaneNumber() == 3
        assert edge.getLength() == pytest.approx(250.0, abs=0.01)
        for lane in edge.getLanes():
            assert lane.getLength() == pytest.approx(250.0, abs=0.01)
            assert lane.getSpeed() >= 30.0  # the limit never caps a vehicle's maximum speed
    for i in range(3):
        assert sum(edge.getLanes()[i].getLength() for edge in edges) == pytest.approx(
            1000.0, abs=0.5
        )
    # the edges close a ring: each ends where the next begins
    for a, b in zip(edges, edges[1:] + edges[:1], strict=True):
        assert a.getToNode() == b.getFromNode()


def test_a_simulation_leaves_no_temporary_folder(tmp_path, monkeypatch) -> None:
    """SUMO's input files exist only while it starts; netconvert's folder goes at once."""
    import tempfile

    from collect.network import network_xml
    from collect.sim import RingSim

    private = tmp_path / "tmp"
    private.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(private))
    network_xml.cache_clear()  # so that netconvert runs here too
    profile = Profile(name="t", scenarios=("d25_av50",))
    with RingSim(profile, "d25_av50", 110.0) as sim:
        state = sim.reset(3)
        state = sim.step(None)
        assert state.t == 2.0 and len(state.ids) == sim.draws.n
    assert list(private.iterdir()) == []
