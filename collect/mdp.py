"""The AVs' decision problem as the environment poses it: what an AV observes (its state
vector), the reward it gets, and the lane seeker, a scripted driver that asks for the better
adjacent lane. Pure functions of the ring's state (`collect.sim.StepState`) and the profile's
`[control]` section; nothing here knows of learning.
"""

from __future__ import annotations

import math

import numpy as np

from collect.profile import Control, Ring, Vehicles
from collect.scenario import AV
from collect.sim import ACTION_KEEP, ACTION_LEFT, ACTION_RIGHT, StepState

OWN_FEATURES = 4  # x, y, u, l of the AV itself
NEIGHBOUR_FEATURES = 5  # x, y, u, l, c of each vehicle within the sensing radius


LANE_WIDTH_M = 3.2  # SUMO's default lane width: the ring's network sets none


def fastest_mps(ring: Ring, vehicles: Vehicles) -> float:
    """The highest speed a vehicle reaches: the largest drawn maximum, capped by the limit."""
    return min(
        ring.speed_limit_mps, max(vehicles.av_max_speed_mps[1], vehicles.hv_max_speed_mps[1])
    )


def observation_bounds(
    cfg: Control, ring: Ring, vehicles: Vehicles
) -> tuple[np.ndarray, np.ndarray]:
    """The bounds (low, high), float32 [state_size], of every feature of `build_states` in the
    profile's encoding, from the ring's geometry and the vehicles' speeds: positions within
    the outermost lane's circle (the ring's radius plus every lane's width, and 1 m), speeds
    from 0 to the fastest vehicle's maximum (capped by the speed limit), lanes 0 .. lanes - 1,
    distances along the ring within half its length; padding (zeros) lies within them, and the
    columns past the last slot (always 0) get [-1, 1]."""
    radius = ring.length_m / (2 * math.pi)
    reach = radius + ring.lanes * LANE_WIDTH_M + 1.0
    top = max(ring.lanes - 1, 1)
    fastest = fastest_mps(ring, vehicles)
    if cfg.state_encoding == "absolute":
        own = [(-reach, reach), (-reach, reach), (0.0, fastest), (0.0, ring.lanes - 1)]
        neighbour = [*own, (0.0, 1.0)]
    else:  # "relative" and "lanes": the same features, in other slots
        u = fastest / cfg.speed_scale_mps
        own = [(-reach / radius, reach / radius)] * 2 + [(0.0, u), (0.0, 1.0)]
        ahead = ring.length_m / 2 / cfg.sensing_radius_m
        lanes_away = (ring.lanes - 1) / top
        neighbour = [(-ahead, ahead), (-lanes_away, lanes_away), (0.0, u), (0.0, 1.0), (-1.0, 1.0)]
    slots = neighbour_slots(cfg.state_size)
    pad = cfg.state_size - OWN_FEATURES - slots * NEIGHBOUR_FEATURES
    bounds = np.array(own + neighbour * slots + [(-1.0, 1.0)] * pad, dtype=np.float64)
    return bounds[:, 0].astype(np.float32), bounds[:, 1].astype(np.float32)


def neighbour_slots(state_size: int) -> int:
    """How many neighbours fit in the state vector after the AV's own features."""
    return (state_size - OWN_FEATURES) // NEIGHBOUR_FEATURES


def build_states(
    s: StepState, agents: np.ndarray, cfg: Control, lanes: int, ring_m: float
) -> np.ndarray:
    """One state vector per agent (rows), float32 [len(agents), state_size].

    Layout: the agent's own 4 features, then up to `neighbour_slots` neighbours within
    `sensing_radius_m` (Euclidean, as the paper's circle), nearest first, 5 features each, then
    zeros (padding, also for unused slots). Encodings:
    - "relative" (default): own (x/R, y/R, u/v, l/(lanes-1)) with R the ring radius and v the
      speed scale; each neighbour (signed distance along the ring / radius, lane offset /
      (lanes-1), u/v, l/(lanes-1), c = +1 AV or -1 HV), so a padded slot (all zeros) never looks
      like a vehicle;
    - "absolute" (the paper's literal one): own (x, y, u, l) and neighbours (x, y, u, l, c with
      c = 1 AV, 0 HV), in SI units and lane numbers.
    """
    n_slots = neighbour_slots(cfg.state_size)
    m = len(agents)
    out = np.zeros((m, cfg.state_size), dtype=np.float32)
    if m == 0:
        return out
    if cfg.state_encoding == "lanes":
        return _lane_slots(s, agents, cfg, lanes, ring_m, out)
    x, y = s.x_m, s.y_m
    d2 = np.square(x[agents, None] - x[None, :]) + np.square(y[agents, None] - y[None, :])
    d2[np.arange(m), agents] = np.inf  # an agent is not its own neighbour
    d2[d2 > cfg.sensing_radius_m**2] = np.inf
    k = min(n_slots, d2.shape[1])
    # the k nearest of each row in order of distance, ties by vehicle index (a stable sort of
    # columns in index order: one sort, where a partition and then a lexsort took 2.6 times as
    # long, and a sort of only the pairs within the circle was no faster); slots beyond the
    # vehicles in range are zeroed below
    order = np.argsort(d2, axis=1, kind="stable")[:, :k]
    present = np.isfinite(np.take_along_axis(d2, order, axis=1))
    return encode_states(s, agents, order, present, cfg, lanes, ring_m, out)


def encode_states(
    s: StepState,
    agents: np.ndarray,
    order: np.ndarray,
    present: np.ndarray,
    cfg: Control,
    lanes: int,
    ring_m: float,
    out: np.ndarray,
) -> np.ndarray:
    """`out` filled with each agent's own features and those of its neighbours `order`
    [agents, k] (vehicle indices, nearest first; zeros where not `present`), in the "relative"
    or "absolute" encoding (`build_states`)."""
    m, k = order.shape
    x, y, u = s.x_m, s.y_m, s.speed_mps
    lane = s.lane.astype(np.float64)
    is_av = s.cls == AV
    top = max(lanes - 1, 1)
    if cfg.state_encoding == "absolute":
        own = np.stack([x[agents], y[agents], u[agents], lane[agents]], axis=1)
        table = np.stack([x, y, u, lane, is_av.astype(np.float64)], axis=1)
        feats = table[order]  # [m, k, 5], one gather
    else:
        radius = ring_m / (2 * math.pi)
        v = cfg.speed_scale_mps
        own = np.stack(
            [x[agents] / radius, y[agents] / radius, u[agents] / v, lane[agents] / top], 1
        )
        table = np.stack([s.pos_m, lane / top, u / v, lane / top, np.where(is_av, 1.0, -1.0)], 1)
        feats = table[order]
        ahead = (feats[:, :, 0] - s.pos_m[agents, None] + ring_m / 2) % ring_m - ring_m / 2
        feats[:, :, 0] = ahead / cfg.sensing_radius_m
        feats[:, :, 1] -= lane[agents, None] / top
    feats[~present] = 0.0
    out[:, :OWN_FEATURES] = own
    out[:, OWN_FEATURES : OWN_FEATURES + k * NEIGHBOUR_FEATURES] = feats.reshape(m, -1)
    return out


def _lane_slots(
    s: StepState, agents: np.ndarray, cfg: Control, lanes: int, ring_m: float, out: np.ndarray
) -> np.ndarray:
    """The "lanes" encoding: the same vehicles and features as "relative", in fixed slots. The
    neighbours within the sensing circle fall into buckets by lane offset (-(lanes-1) ..
    lanes-1) and side (ahead, behind); each bucket holds its `k` nearest along the ring, nearest
    first, so the leader in the agent's own lane is always in the same slot."""
    m = len(agents)
    offsets = 2 * lanes - 1
    buckets = 2 * offsets
    k = neighbour_slots(cfg.state_size) // buckets
    x, y, u = s.x_m, s.y_m, s.speed_mps
    lane = s.lane.astype(np.int64)
    d2 = np.square(x[agents, None] - x[None, :]) + np.square(y[agents, None] - y[None, :])
    seen = d2 <= cfg.sensing_radius_m**2
    seen[np.arange(m), agents] = False  # an agent is not its own neighbour
    # only the pairs (agent row, vehicle) within the circle, in row then vehicle-index order
    pair_row, pair_j = np.nonzero(seen)
    me = agents[pair_row]
    pair_ahead = (s.pos_m[pair_j] - s.pos_m[me] + ring_m / 2) % ring_m - ring_m / 2
    pair_offset = lane[pair_j] - lane[me]
    pair_bucket = (pair_offset + lanes - 1) * 2 + (pair_ahead < 0)
    # by row, bucket, distance along the ring; ties by vehicle index (a stable sort)
    order = np.lexsort((np.abs(pair_ahead), pair_bucket, pair_row))
    group = pair_row[order] * buckets + pair_bucket[order]  # nondecreasing
    rank = np.arange(len(order)) - np.searchsorted(group, group, side="left")
    kept = order[rank < k]
    rows, j = pair_row[kept], pair_j[kept]
    ahead, offset = pair_ahead[kept], pair_offset[kept]
    slot = pair_bucket[kept] * k + rank[rank < k]
    top = max(lanes - 1, 1)
    feats = np.stack(
        [
            ahead / cfg.sensing_radius_m,
            offset / top,
            u[j] / cfg.speed_scale_mps,
            lane[j] / top,
            np.where(s.cls[j] == AV, 1.0, -1.0),
        ],
        axis=1,
    )
    radius = ring_m / (2 * math.pi)
    out[:, 0] = x[agents] / radius
    out[:, 1] = y[agents] / radius
    out[:, 2] = u[agents] / cfg.speed_scale_mps
    out[:, 3] = lane[agents] / top
    base = OWN_FEATURES + slot * NEIGHBOUR_FEATURES
    out[rows[:, None], base[:, None] + np.arange(NEIGHBOUR_FEATURES)] = feats
    return out


def follower_speeds(s: StepState, agents: np.ndarray) -> np.ndarray:
    """The speed of the vehicle right behind each of `agents` in its lane (the one whose leader
    it is); an AV alone in its lane counts its own speed [m/s]."""
    follower = np.full(len(s.ids), -1, np.int64)
    behind = np.flatnonzero(s.leader >= 0)
    follower[s.leader[behind]] = behind
    mine = follower[agents]
    return np.where(mine >= 0, s.speed_mps[mine], s.speed_mps[agents])


def reward_parts(
    speed_mps: np.ndarray,
    lane_change: np.ndarray,
    cfg: Control,
    follower_mps: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """The reward's parts, keyed like the profile's weights: w_speed·u, -w_lane_change·I and
    w_follower·u_f (u_f: `follower_speeds`; needed only where w_follower is not 0)."""
    parts = {
        "speed": cfg.w_speed * speed_mps,
        "lane_change": -cfg.w_lane_change * (lane_change != 0),
    }
    if cfg.w_follower:  # the paper's AV has no such part: its reward stays bit for bit
        parts["follower"] = cfg.w_follower * follower_mps
    return parts


def state_reward_parts(s: StepState, agents: np.ndarray, cfg: Control) -> dict[str, np.ndarray]:
    """`reward_parts` of `agents` at the ring's state `s` (the follower's speed read from it
    where w_follower asks for it)."""
    follower = follower_speeds(s, agents) if cfg.w_follower else None
    return reward_parts(s.speed_mps[agents], s.lane_change[agents], cfg, follower)


def reward(s: StepState, agents: np.ndarray, cfg: Control) -> np.ndarray:
    """r_t = w_speed·u_t - w_lane_change·I_t (+ w_follower·u_f,t) per AV of `agents`, I_t = 1
    when its lane change completed in the step that ended at t (float64)."""
    parts = state_reward_parts(s, agents, cfg)
    total = parts["speed"] + parts["lane_change"]
    return total + parts["follower"] if "follower" in parts else total


def observe(
    s: StepState, agents: np.ndarray, cfg: Control, lanes: int, ring_m: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What the AVs see at a step: (states float32, possible actions bool, rewards float64).
    The possible actions are the simulation's (`RingSim.possible_actions`)."""
    if s.possible is None:
        raise ValueError(
            f"the state at t = {s.t:g} s carries no possible actions: the AVs do not act"
        )
    states = build_states(s, agents, cfg, lanes, ring_m)
    return states, s.possible, reward(s, agents, cfg)


def random_valid(mask: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A uniformly random possible action per row of `mask`."""
    weights = mask / mask.sum(axis=1, keepdims=True)
    return (rng.random((len(mask), 1)) > np.cumsum(weights, axis=1)).sum(axis=1)


def lane_prospects(
    s: StepState, agents: np.ndarray, lanes: int, ring_m: float, radius_m: float
) -> np.ndarray:
    """What each AV could drive at in its own lane and in the lanes beside it: the speed of the
    nearest vehicle ahead in that lane within `radius_m` along the ring, +inf where there is
    none (a free lane), NaN where the lane does not exist; float64 [len(agents), 3], columns in
    the order of the actions (keep, left, right) [m/s]."""
    ahead = (s.pos_m[None, :] - s.pos_m[agents, None]) % ring_m  # [m, n], 0 for the AV itself
    ahead[np.arange(len(agents)), agents] = np.inf
    ahead[ahead > radius_m] = np.inf
    lane = s.lane.astype(np.int64)
    own = lane[agents]
    out = np.full((len(agents), 3), np.nan)
    for column, offset in ((ACTION_KEEP, 0), (ACTION_LEFT, 1), (ACTION_RIGHT, -1)):
        target = own + offset
        in_lane = np.where(lane[None, :] == target[:, None], ahead, np.inf)
        nearest = np.argmin(in_lane, axis=1)
        found = np.isfinite(in_lane[np.arange(len(agents)), nearest])
        speed = np.where(found, s.speed_mps[nearest], np.inf)
        out[:, column] = np.where((target >= 0) & (target < lanes), speed, np.nan)
    return out


def seek_lanes(prospects: np.ndarray, mask: np.ndarray, gain_mps: float) -> np.ndarray:
    """The lane seeker's actions (int8): the possible adjacent lane whose prospect
    (`lane_prospects`) beats the own lane's by more than `gain_mps`, the better of the two
    where both do (left on a tie, the overtaking side); keep otherwise."""
    with np.errstate(invalid="ignore"):  # inf - inf (open road on both sides) is NaN, kept out
        gain = prospects[:, 1:] - prospects[:, :1]  # left, right against own
    gain = np.where(np.isnan(gain), -np.inf, gain)
    gain[~mask[:, 1:]] = -np.inf
    best = np.argmax(gain, axis=1)  # 0 left, 1 right; the first on a tie
    chosen = np.where(gain[np.arange(len(gain)), best] > gain_mps, best + 1, ACTION_KEEP)
    return chosen.astype(np.int8)
