"""Reading one committed episode back, for the collector and the viewers (`collect/` and `viz/`
read lake files only through here): its record, its seed, its recorded actions."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from lake.writer import episode_file, episode_record

NO_ACTION = -1  # the action read where the column is null (no policy acted on the row)


def record(lake: Path, run: str, phase: str, scenario: str, episode: int) -> dict[str, Any] | None:
    """The committed `episodes` record of an episode as a dict, None where it is not committed."""
    return episode_record(lake, run, phase, scenario, episode)


def actions(
    lake: Path, run: str, phase: str, scenario: str, episode: int, n_vehicles: int
) -> np.ndarray:
    """The recorded actions of a committed episode, int8 [steps, vehicles] (row k is the step
    at t = (k + 1) · step_s; steps rows are written step by step, vehicle by vehicle),
    NO_ACTION where null."""
    path = episode_file(lake, "steps", run, phase, scenario, episode)
    action = pq.read_table(path, columns=["action"])["action"].fill_null(NO_ACTION)
    return action.to_numpy().astype(np.int8).reshape(-1, n_vehicles)
