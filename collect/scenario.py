"""One episode's vehicles: classes, maximum speeds, departure slots and the AVs' fleets, drawn
from its seed."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from collect.profile import Profile, fleet_counts, parse_scenario, vehicle_counts
from lake.schema import CLASSES

AV, HV = CLASSES.index("AV"), CLASSES.index("HV")  # the codes of the lake's `cls` dictionary
NO_FLEET = -1  # the fleet code of an HV


@dataclass(frozen=True)
class Draws:
    """Everything random about one episode's vehicles, drawn from its seed."""

    cls: np.ndarray  # int8 codes, AV or HV, per vehicle index
    max_speed_mps: np.ndarray  # float64
    depart_lane: np.ndarray  # int8
    depart_pos_m: np.ndarray  # float64, front bumper along the ring
    fleet: np.ndarray  # int8 index into `fleet_names` per vehicle, NO_FLEET for HVs
    fleet_names: tuple[str, ...]  # the profile's fleets (`Profile.av_fleets`), in order

    @property
    def n(self) -> int:
        return len(self.cls)


def draw_vehicles(profile: Profile, scenario: str, seed: int) -> Draws:
    """Classes, maximum speeds, departure slots and fleets, all from `seed`.

    Departures: the ring is cut into `insertion_slot_m` slots per lane; N distinct slots are drawn
    uniformly (random lanes and positions), and each vehicle is placed at a uniform offset within
    its slot that keeps at least the minimum gap to the next slot, so every vehicle can be
    inserted at standstill in the first step.

    Fleets: `fleet_counts` AVs per declared fleet, the AVs dealt to them in a uniformly random
    order. They are drawn last, so the classes, speeds and departures of a profile are the same
    with and without fleets (its baseline too); without fleets every AV is in the one fleet and
    nothing more is drawn.
    """
    density, share = parse_scenario(scenario)
    ring, veh, sim = profile.ring, profile.vehicles, profile.sim
    n, n_av = vehicle_counts(density, share, ring.lanes, ring.length_m)
    rng = np.random.default_rng(seed)

    cls = np.full(n, HV, dtype=np.int8)
    cls[rng.choice(n, size=n_av, replace=False)] = AV
    lo = np.where(cls == AV, veh.av_max_speed_mps[0], veh.hv_max_speed_mps[0])
    hi = np.where(cls == AV, veh.av_max_speed_mps[1], veh.hv_max_speed_mps[1])
    max_speed = rng.uniform(lo, hi)

    per_lane = int(ring.length_m // sim.insertion_slot_m)
    slots = rng.choice(per_lane * ring.lanes, size=n, replace=False)
    lane = (slots // per_lane).astype(np.int8)
    play = sim.insertion_slot_m - veh.length_m - veh.min_gap_m - 0.5  # [m] > 0 by profile check
    front = (slots % per_lane) * sim.insertion_slot_m + veh.length_m + rng.uniform(0.0, play, n)

    fleets = profile.av_fleets()
    fleet = np.full(n, NO_FLEET, dtype=np.int8)
    avs = np.flatnonzero(cls == AV)
    counts = fleet_counts(n_av, tuple(f.share for f in fleets))
    dealt = rng.permutation(avs) if profile.fleets else avs
    fleet[dealt] = np.repeat(np.arange(len(fleets), dtype=np.int8), counts)
    return Draws(
        cls=cls,
        max_speed_mps=max_speed,
        depart_lane=lane,
        depart_pos_m=front % ring.length_m,
        fleet=fleet,
        fleet_names=tuple(f.name for f in fleets),
    )
