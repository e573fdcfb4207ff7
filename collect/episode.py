"""One committed episode: draw, simulate, stream into the lake, commit."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from collect.profile import Profile
from collect.scenario import AV, draw_vehicles
from collect.sim import Controller, run_episode, vehicles_table
from lake.writer import EpisodeWriter, is_committed


def collect_episode(
    profile: Profile,
    lake: Path,
    run: str,
    phase: str,
    scenario: str,
    episode: int,
    seed: int,
    controller: Controller | None = None,
    progress: Callable[[float], None] | None = None,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any] | None:
    """Run and commit one episode; None if it was already committed (resume skips it).

    `extra` fills the learning columns of the episodes record (reward, loss, epsilon, ...).
    """
    if is_committed(lake, run, phase, scenario, episode):
        return None
    draws = draw_vehicles(profile, scenario, seed)
    with EpisodeWriter(lake, run, phase, scenario, episode, profile.lake.compression_level) as w:
        stats, ids = run_episode(
            profile, draws, seed, episode, w.write_steps, controller=controller, progress=progress
        )
        record = {
            "seed": seed,
            "sim_s": profile.sim.sim_s,
            "step_s": profile.sim.step_s,
            "n_vehicles": draws.n,
            "n_av": int((draws.cls == AV).sum()),
            "lane_changes": stats.lane_changes,
            "wall_s": stats.wall_s,
            "total_reward": None,
            "mean_loss": None,
            "epsilon": None,
            "learning_rate": None,
            "checkpoint": None,
        } | (extra or {})
        w.commit(vehicles_table(draws, ids, episode), record)
    return {"rows": stats.rows, "wall_s": stats.wall_s}
