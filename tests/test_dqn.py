"""The DQN's parts on hand-made inputs: schedule, state layout, masking, TD update, target sync."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from collect.dqn import (
    Learner,
    QNetwork,
    ReplayBuffer,
    epsilon,
    learning_rate,
    sync_due,
    sync_target,
    td_update,
    update,
)
from collect.mdp import build_states, follower_speeds, neighbour_slots, reward_parts
from collect.profile import Control, Dqn
from collect.scenario import AV, HV
from collect.sim import StepState, action_mask, ring_leaders

RING_M = 1000.0
RADIUS = RING_M / (2 * math.pi)


@pytest.mark.parametrize(
    "episode, expected",
    [(0, 1.0), (30, 0.01 + 0.99 * math.exp(-0.1)), (300, 0.01 + 0.99 / math.e), (2000, 0.0112599)],
)
def test_epsilon_schedule_of_the_paper(episode: int, expected: float) -> None:
    assert epsilon(episode, 1.0, 0.01, 300.0) == pytest.approx(expected, abs=1e-6)


def test_learning_rate_decays_by_0_99_per_episode() -> None:
    assert learning_rate(0, 1e-3, 0.99) == pytest.approx(1e-3)
    assert learning_rate(100, 1e-3, 0.99) == pytest.approx(1e-3 * 0.366032, rel=1e-5)
    # applied once per 20 episodes: constant within a block, 0.99 per block
    assert learning_rate(19, 1e-3, 0.99, 20) == pytest.approx(1e-3)
    assert learning_rate(20, 1e-3, 0.99, 20) == pytest.approx(0.99e-3)
    assert learning_rate(1999, 1e-3, 0.99, 20) == pytest.approx(1e-3 * 0.99**99)


def ring_state(pos: list[float], lane: list[int], cls: list[int], speed: list[float]) -> StepState:
    """Vehicles on the ring's centre-line circle (lane offsets ignored for x, y)."""
    pos_m = np.array(pos)
    angle = 2 * math.pi * pos_m / RING_M
    n = len(pos)
    return StepState(
        t=100.0,
        ids=[f"v{i}" for i in range(n)],
        cls=np.array(cls, np.int8),
        lane=np.array(lane, np.int8),
        pos_m=pos_m,
        x_m=RADIUS * np.cos(angle),
        y_m=RADIUS * np.sin(angle),
        speed_mps=np.array(speed),
        leader=np.full(n, -1, np.int32),
        gap_m=np.full(n, np.nan),
        tau_s=np.full(n, 1.5),
        lane_change=np.zeros(n, np.int8),
    )


def test_state_vector_layout_ordering_and_padding() -> None:
    # agent 0 at 500 m; neighbours 20 m ahead (AV), 10 m behind (HV), 60 m ahead (HV),
    # and one 300 m away, outside the 100 m sensing circle
    s = ring_state(
        [500.0, 520.0, 490.0, 560.0, 800.0],
        [1, 2, 0, 1, 1],
        [AV, AV, HV, HV, AV],
        [20, 25, 15, 18, 30],
    )
    cfg = Control()
    out = build_states(s, np.array([0]), cfg, 3, RING_M)
    assert out.shape == (1, 200) and out.dtype == np.float32
    assert neighbour_slots(200) == 39
    own = out[0, :4]
    assert own[0] == pytest.approx(s.x_m[0] / RADIUS) and own[1] == pytest.approx(s.y_m[0] / RADIUS)
    assert own[2] == pytest.approx(20 / 30) and own[3] == pytest.approx(0.5)
    n1, n2, n3 = out[0, 4:9], out[0, 9:14], out[0, 14:19]
    # nearest first: 10 m behind, then 20 m ahead, then 60 m ahead
    assert n1.tolist() == pytest.approx([-0.1, -0.5, 0.5, 0.0, -1.0], abs=1e-4)
    assert n2.tolist() == pytest.approx([0.2, 0.5, 25 / 30, 1.0, 1.0], abs=1e-4)
    assert n3.tolist() == pytest.approx([0.6, 0.0, 0.6, 0.5, -1.0], abs=1e-4)
    assert not out[0, 19:].any()  # the far vehicle is not seen; the rest is padding


def test_absolute_encoding_is_the_papers_literal_one() -> None:
    s = ring_state([500.0, 520.0], [1, 2], [AV, HV], [20.0, 25.0])
    cfg = Control(state_encoding="absolute")
    out = build_states(s, np.array([0]), cfg, 3, RING_M)
    assert out[0, :4].tolist() == pytest.approx([s.x_m[0], s.y_m[0], 20.0, 1.0], abs=1e-4)
    assert out[0, 4:9].tolist() == pytest.approx([s.x_m[1], s.y_m[1], 25.0, 2.0, 0.0], abs=1e-4)
    assert not out[0, 9:].any()


def test_a_full_neighbourhood_fills_exactly_the_slots() -> None:
    pos = [500.0] + [500.0 + 2.0 * (k + 1) for k in range(45)]
    s = ring_state(pos, [0] * 46, [AV] * 46, [10.0] * 46)
    out = build_states(s, np.array([0]), Control(), 3, RING_M)
    ahead = out[0, 4 : 4 + 39 * 5].reshape(39, 5)[:, 0]
    assert np.all(np.diff(ahead) > 0)  # ordered by distance
    assert ahead[-1] == pytest.approx(0.78, abs=1e-4)  # the 39th nearest, 78 m ahead
    assert out[0, 199] == 0.0


def test_lanes_encoding_puts_each_neighbour_in_its_lane_and_side_slot() -> None:
    # agent 0 at 500 m in lane 1; 20 m ahead in lane 2 (AV), 10 m behind in lane 0 (HV), 60 and
    # 30 m ahead in its own lane (HVs), 15 m behind in its own lane (AV), one 300 m away
    s = ring_state(
        [500.0, 520.0, 490.0, 560.0, 530.0, 485.0, 800.0],
        [1, 2, 0, 1, 1, 1, 1],
        [AV, AV, HV, HV, HV, AV, AV],
        [20, 25, 15, 18, 17, 19, 30],
    )
    cfg = Control(state_encoding="lanes")
    out = build_states(s, np.array([0]), cfg, 3, RING_M)
    assert out[0, :4].tolist() == pytest.approx(
        build_states(s, np.array([0]), Control(), 3, RING_M)[0, :4]
    )
    k = neighbour_slots(200) // 10  # lane offsets -2..2, ahead and behind: 10 buckets of 3
    slots = out[0, 4 : 4 + 30 * 5].reshape(10, k, 5)

    def bucket(offset: int, behind: bool) -> np.ndarray:
        return slots[(offset + 2) * 2 + behind]

    own_ahead = bucket(0, False)
    assert own_ahead[0].tolist() == pytest.approx([0.3, 0.0, 17 / 30, 0.5, -1.0], abs=1e-4)
    assert own_ahead[1].tolist() == pytest.approx([0.6, 0.0, 0.6, 0.5, -1.0], abs=1e-4)
    assert not own_ahead[2].any()
    assert bucket(0, True)[0].tolist() == pytest.approx([-0.15, 0.0, 19 / 30, 0.5, 1.0], abs=1e-4)
    assert bucket(1, False)[0].tolist() == pytest.approx([0.2, 0.5, 25 / 30, 1.0, 1.0], abs=1e-4)
    assert bucket(-1, True)[0].tolist() == pytest.approx([-0.1, -0.5, 0.5, 0.0, -1.0], abs=1e-4)
    # five neighbours seen, nothing else written (the far vehicle, offsets +-2, the spare slots)
    assert np.count_nonzero(slots[:, :, 4]) == 5 and not out[0, 4 + 30 * 5 :].any()


def test_lanes_encoding_keeps_the_nearest_k_of_a_crowded_lane() -> None:
    pos = [500.0] + [500.0 + 2.0 * (k + 1) for k in range(10)]
    s = ring_state(pos, [0] * 11, [AV] * 11, [10.0] * 11)
    out = build_states(s, np.array([0]), Control(state_encoding="lanes"), 3, RING_M)
    slots = out[0, 4 : 4 + 30 * 5].reshape(10, 3, 5)
    own_ahead = slots[(0 + 2) * 2, :, 0]
    assert own_ahead.tolist() == pytest.approx([0.02, 0.04, 0.06], abs=1e-5)
    assert np.count_nonzero(slots[:, :, 4]) == 3


def test_dueling_network_centres_the_advantages() -> None:
    torch.manual_seed(0)
    net = QNetwork(200, (32, 16), dueling=True)
    x = torch.randn(5, 200)
    h = net.net(x)
    a = net.advantage(h)
    q = net(x)
    assert torch.allclose(q.mean(dim=1, keepdim=True), net.value(h), atol=1e-5)
    assert torch.allclose(
        q - q.mean(dim=1, keepdim=True), a - a.mean(dim=1, keepdim=True), atol=1e-5
    )


def test_double_dqn_values_the_online_networks_choice_with_the_target() -> None:
    torch.manual_seed(0)
    online, target = QNetwork(4, (8,)), QNetwork(4, (8,))
    s2 = torch.randn(16, 4)
    mask2 = torch.ones(16, 3, dtype=torch.bool)
    mask2[:, 1] = False  # left impossible: never chosen, never valued
    with torch.no_grad():
        best = online(s2).masked_fill(~mask2, -torch.inf).argmax(dim=1)
        expected = 0.5 * target(s2).gather(1, best[:, None]).squeeze(1)
    batch = (torch.zeros(16, 4), torch.zeros(16, dtype=torch.long), torch.zeros(16), s2, mask2)
    opt = torch.optim.SGD(online.parameters(), lr=0.0)  # no step: the loss is the target's
    with torch.no_grad():
        q = online(batch[0]).gather(1, batch[1][:, None]).squeeze(1)
    loss = td_update(online, target, opt, batch, 0.5, double=True)
    assert loss == pytest.approx(torch.nn.functional.smooth_l1_loss(q, expected).item(), rel=1e-5)
    plain = td_update(online, target, opt, batch, 0.5, double=False)
    assert plain != pytest.approx(loss, rel=1e-6)  # the max over the target differs here


def test_action_mask_at_the_edge_lanes() -> None:
    mask = action_mask(np.array([0, 1, 2], np.int8), 3)
    # columns: keep, left, right
    assert mask[0].tolist() == [True, True, False]  # rightmost: no right
    assert mask[1].tolist() == [True, True, True]
    assert mask[2].tolist() == [True, False, True]  # leftmost: no left


def test_reward_parts_match_the_weights() -> None:
    cfg = Control(w_speed=0.1, w_lane_change=1.0)
    parts = reward_parts(np.array([20.0, 10.0]), np.array([0, -1], np.int8), cfg)
    assert parts["speed"].tolist() == pytest.approx([2.0, 1.0])
    assert parts["lane_change"].tolist() == pytest.approx([0.0, -1.0])


def test_the_follower_part_prices_the_speed_of_the_vehicle_behind() -> None:
    """w_follower·u_f: the speed of the vehicle whose leader the AV is; an AV alone in its lane
    counts its own speed; at w_follower = 0 (the paper's AV) there is no such part."""
    # lane 0: vehicles 0 (AV, at 10 m), 1 (HV, at 5 m, behind 0), 2 (HV, at 50 m, ahead of 0)
    # lane 1: vehicle 3 (AV) alone
    lane = np.array([0, 0, 0, 1], np.int8)
    pos = np.array([10.0, 5.0, 50.0, 30.0])
    leader, _ = ring_leaders(lane, pos, 5.0, 1000.0)
    speed = np.array([20.0, 12.0, 25.0, 18.0])
    s = SimpleNamespace(ids=["a", "b", "c", "d"], leader=leader, speed_mps=speed)
    agents = np.array([0, 3])
    assert follower_speeds(s, agents).tolist() == [12.0, 18.0]
    cfg = Control(w_speed=0.1, w_lane_change=1.0, w_follower=0.05)
    parts = reward_parts(speed[agents], np.array([1, 0], np.int8), cfg, follower_speeds(s, agents))
    assert parts["follower"].tolist() == pytest.approx([0.6, 0.9])
    assert sorted(parts) == ["follower", "lane_change", "speed"]
    assert "follower" not in reward_parts(speed[agents], np.zeros(2, np.int8), Control())


def test_one_update_lowers_the_td_loss_on_a_fixed_batch() -> None:
    torch.manual_seed(0)
    online, target = QNetwork(200, (256, 128, 64)), QNetwork(200, (256, 128, 64))
    target.load_state_dict(online.state_dict())
    opt = torch.optim.Adam(online.parameters(), lr=1e-3)
    g = torch.Generator().manual_seed(1)
    batch = (
        torch.randn(64, 200, generator=g),
        torch.randint(0, 3, (64,), generator=g),
        torch.rand(64, generator=g) * 3,
        torch.randn(64, 200, generator=g),
        torch.ones(64, 3, dtype=torch.bool),
    )
    before = td_update(online, target, opt, batch, 0.99)
    after = td_update(online, target, opt, batch, 0.99)
    assert after < before


def test_target_network_changes_only_at_a_sync() -> None:
    cfg = Dqn(batch_size=8, target_sync_updates=3)
    learner = Learner.new(cfg, 200, seed=0)
    buffer = ReplayBuffer(cfg.buffer_size, 200)

    def learn() -> None:  # the loop's learn and sync lines
        if update(learner, buffer, cfg, rng) is not None and sync_due(learner, cfg):
            sync_target(learner)

    rng = np.random.default_rng(0)
    assert update(learner, buffer, cfg, rng) is None  # no minibatch yet: no update
    s = rng.standard_normal((32, 200)).astype(np.float32)
    buffer.add(
        s, rng.integers(0, 3, 32), rng.random(32).astype(np.float32), s, np.ones((32, 3), bool)
    )

    def target_weights() -> torch.Tensor:
        return torch.cat([p.detach().flatten().clone() for p in learner.target.parameters()])

    start = target_weights()
    learn()
    learn()
    assert torch.equal(target_weights(), start)  # two updates: no sync yet
    learn()  # the third update syncs
    assert learner.updates == 3
    synced = target_weights()
    online = torch.cat([p.detach().flatten() for p in learner.online.parameters()])
    assert not torch.equal(synced, start) and torch.equal(synced, online)


def test_replay_buffer_wraps_around() -> None:
    buf = ReplayBuffer(capacity=5, state_size=2)
    for k in range(3):
        s = np.full((3, 2), k, np.float32)
        buf.add(s, np.full(3, k), np.full(3, k, np.float32), s, np.ones((3, 3), bool))
    assert buf.size == 5
    assert sorted(buf.a.tolist()) == [1, 1, 2, 2, 2]
