"""An episode's rows for the lake: `steps` as Arrow record batches, and its `vehicles` table.

Steps are appended to a preallocated buffer of a whole number of steps that becomes one record
batch (one Parquet row group) when full, so memory does not grow with episode length.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from collect.scenario import AV, Draws
from collect.sim import ACTION_LEFT, ACTION_RIGHT, StepState
from lake.schema import CLASSES, STEPS, VEHICLES


class StepRows:
    """Preallocated columns for a whole number of steps; emptied into one record batch."""

    def __init__(self, cls: np.ndarray, episode: int, row_group_rows: int) -> None:
        """Rows of `episode`'s vehicles (classes `cls`), as many steps per batch as fit in
        `row_group_rows` rows (at least one)."""
        n_vehicles = len(cls)
        steps = max(1, row_group_rows // max(n_vehicles, 1))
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
        self.could_left = np.zeros(rows, bool)
        self.could_right = np.zeros(rows, bool)
        self.reward = np.empty(rows, np.float32)
        self._veh = np.tile(np.arange(n_vehicles, dtype=np.int32), steps)
        self._cls = np.tile(cls, steps)
        self._agents = np.flatnonzero(cls == AV)  # the rows of `possible`
        self._dictionary = pa.array(CLASSES)
        self.used = 0
        self.lane_changes = 0  # completed in the rows appended so far

    @property
    def full(self) -> bool:
        return self.used == self.steps

    def append(self, s: StepState, action: np.ndarray | None, reward: np.ndarray | None) -> None:
        """One step's rows; `action` and `reward` per vehicle where the AVs act (their possible
        actions are `s.possible`), None where no policy acts."""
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
        self.could_left[a:b] = self.could_right[a:b] = False
        if action is not None:
            self.could_left[a + self._agents] = s.possible[:, ACTION_LEFT]
            self.could_right[a + self._agents] = s.possible[:, ACTION_RIGHT]
        self.used += 1
        self.lane_changes += int(np.count_nonzero(s.lane_change))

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
            *(
                pa.array(could[:rows], mask=no_action)
                if not no_action.all()
                else pa.nulls(rows, pa.bool_())
                for could in (self.could_left, self.could_right)
            ),
            pa.array(reward, mask=np.isnan(reward))
            if not no_action.all()
            else pa.nulls(rows, pa.float32()),
        ]
        self.used = 0
        return pa.RecordBatch.from_arrays(columns, schema=STEPS)


def vehicles_table(draws: Draws, ids: list[str], episode: int) -> pa.Table:
    """The `vehicles` rows of an episode: one per vehicle, as drawn (an HV's fleet is null)."""
    return pa.Table.from_arrays(
        [
            pa.array(np.full(draws.n, episode, np.int32)),
            pa.array(np.arange(draws.n, dtype=np.int32)),
            pa.array(ids),
            pa.DictionaryArray.from_arrays(pa.array(draws.cls), pa.array(CLASSES)),
            pa.array(draws.max_speed_mps.astype(np.float32)),
            pa.array(draws.depart_lane),
            pa.array(draws.depart_pos_m.astype(np.float32)),
            pa.DictionaryArray.from_arrays(
                pa.array(draws.fleet, mask=draws.fleet < 0), pa.array(draws.fleet_names)
            ),
        ],
        schema=VEHICLES,
    )
