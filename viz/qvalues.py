"""The DQN's view of a recorded episode: each AV's Q-values at each of its decisions.

An evaluation episode names the checkpoint it ran with (`episodes.checkpoint`); the lake keeps
every vehicle's position, lane, speed and class at every step, so the state each AV saw can be
rebuilt from the rows and fed to that checkpoint's network. The greedy choice of the rebuilt
Q-values must be the action the lake recorded (the states are rebuilt from the lake's float32
positions, the simulation used float64, so a near-tie may rarely flip; the caller counts it).

This is viz's one use of `collect`: `q_values` imports the state builder, the action mask, the
network and the profile loader from it, so that the replay evaluates exactly the network the
episode ran, and nothing of the DQN is written twice.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import duckdb
import numpy as np

from lake.schema import CLASSES
from viz.sources import Missing

ACTIONS = ("keep", "left", "right")  # the DQN's action codes 0, 1, 2


@dataclass(frozen=True)
class QValues:
    """Per AV decision (rows ordered by t, then veh): the Q-values and what was chosen."""

    t: np.ndarray  # [s]
    veh: np.ndarray
    q: np.ndarray  # float32 [n, 3]; NaN where the action is impossible (masked)
    greedy: np.ndarray  # the masked argmax of q
    recorded: np.ndarray  # the lake's `action`
    checkpoint: str

    @property
    def agreement(self) -> float:
        """Share of decisions where the rebuilt greedy action is the recorded one."""
        return float(np.mean(self.greedy == self.recorded)) if len(self.t) else 1.0


def episode_checkpoint(con: duckdb.DuckDBPyConnection, key) -> str | Missing:
    """The checkpoint an episode ran with, relative to the lake root, or why there is none."""
    row = con.execute(
        "select checkpoint from episodes where run = ? and phase = ? and scenario = ? "
        "and episode = ?",
        key.params(),
    ).fetchone()
    if row is None or row[0] is None:
        return Missing(
            "episodes.checkpoint",
            f"{key.phase} episodes name no checkpoint (only eval episodes do), so no Q-values",
        )
    return row[0]


def q_values(con: duckdb.DuckDBPyConnection, key, lake: Path, checkpoint: str) -> QValues | Missing:
    """Rebuild every DQN decision's state of the episode `key` and run the checkpoint on it."""
    import torch

    from collect.checkpoint import CheckpointDamaged, read_checkpoint
    from collect.dqn import q_network
    from collect.mdp import build_states
    from collect.profile import profile_from_dict

    if "," in checkpoint:  # `collect.train.CHECKPOINT_SEP`: one checkpoint per fleet's network
        return Missing(
            "episodes.checkpoint",
            f"{key} ran several networks (fleets: {checkpoint}); Q-values are drawn for one",
        )
    path = Path(lake) / checkpoint
    if not path.exists():
        return Missing("episodes.checkpoint", f"{checkpoint} is not in the lake {lake}")
    (profile_json,) = con.execute("select profile from runs where run = ?", [key.run]).fetchone()
    profile = profile_from_dict(json.loads(profile_json))
    cfg, lanes, ring_m = profile.control, profile.ring.lanes, profile.ring.length_m
    torch.set_num_threads(profile.dqn.torch_threads)  # as collection ran: small batches, one thread
    network = q_network(profile.dqn, cfg.state_size)
    try:
        state = read_checkpoint(path)  # its SHA-256 checked
    except CheckpointDamaged as e:
        return Missing("episodes.checkpoint", str(e))
    network.load_state_dict(state["online"])
    network.eval()

    rows = con.execute(
        "select t, veh, cls = 'AV' as is_av, lane, pos_m, x_m, y_m, speed_mps, action, "
        "coalesce(could_left, false) as could_left, coalesce(could_right, false) as could_right "
        "from steps where run = ? and phase = ? and scenario = ? and episode = ? "
        "order by t, veh",
        key.params(),
    ).fetchnumpy()
    t_all = np.asarray(rows["t"])
    n = int(np.asarray(rows["veh"]).max()) + 1
    steps = len(t_all) // n  # every vehicle is on the ring at every step
    grid = {k: np.asarray(v).reshape(steps, n) for k, v in rows.items() if k != "action"}
    action = np.ma.asarray(rows["action"]).reshape(steps, n)
    agents = np.flatnonzero(grid["is_av"][0])
    cls = np.where(grid["is_av"][0], CLASSES.index("AV"), CLASSES.index("HV")).astype(np.int8)
    out_t, out_veh, out_q, out_mask, out_rec = [], [], [], [], []
    decided = np.flatnonzero(~np.ma.getmaskarray(action)[:, agents].all(axis=1))
    # the last row's action is keep by the environment's convention, never carried out (the
    # episode ends there): not a decision of the policy
    decided = decided[decided < steps - 1]
    with torch.no_grad():
        for i in decided:
            state = SimpleNamespace(  # the parts of collect.sim.StepState the state reads
                cls=cls,
                lane=grid["lane"][i],
                pos_m=grid["pos_m"][i].astype(np.float64),
                x_m=grid["x_m"][i].astype(np.float64),
                y_m=grid["y_m"][i].astype(np.float64),
                speed_mps=grid["speed_mps"][i].astype(np.float64),
            )
            states = build_states(state, agents, cfg, lanes, ring_m)
            out_q.append(network(torch.from_numpy(states)).numpy())
            # the possible actions the policy chose from, as the lake recorded them
            keep = np.ones(len(agents), bool)
            left, right = grid["could_left"][i][agents], grid["could_right"][i][agents]
            out_mask.append(np.column_stack([keep, left, right]))
            out_t.append(np.full(len(agents), grid["t"][i][0]))
            out_veh.append(agents)
            out_rec.append(np.ma.filled(action[i, agents], -1))
    if not out_q:
        return Missing("steps.action", f"{key}: no DQN decision recorded")
    q = np.concatenate(out_q).astype(np.float32)
    mask = np.concatenate(out_mask)
    q[~mask] = np.nan
    return QValues(
        t=np.concatenate(out_t),
        veh=np.concatenate(out_veh).astype(np.int32),
        q=q,
        greedy=np.where(mask, np.nan_to_num(q, nan=-np.inf), -np.inf).argmax(axis=1),
        recorded=np.concatenate(out_rec).astype(np.int64),
        checkpoint=checkpoint,
    )
