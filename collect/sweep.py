"""A collection as a set of independent jobs run in separate processes (one SUMO per process).

Jobs: one per baseline, evaluation and comparator (`keep`, `random`) episode, and one per
scenario's training (its evaluation jobs wait for it; the comparators need no training). Each
job commits its own episodes, so the lake is the same whatever the number of workers, and a
rerun skips what is already committed.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from collect.executors import Executor
from collect.jobs import Job
from collect.profile import Profile, parse_scenario, vehicle_counts
from collect.progress import episode_note, progress_display
from lake.schema import COMPARATOR_PHASES


def plan(profile: Profile, scenarios: tuple[str, ...], phases: tuple[str, ...]) -> list[Job]:
    """Training jobs first, the most vehicles first (the longest: so that the last to finish are
    short), then evaluation (after its training), baseline and the comparators, then the
    baseline episodes of the single-class `idm` rings."""
    jobs: list[Job] = []
    evaluations = range(profile.eval.episodes)
    for scenario in sorted(scenarios, key=lambda s: _vehicles(profile, s), reverse=True):
        if "train" in phases:
            jobs.append(Job("train", scenario, tuple(range(profile.train.episodes))))
    for scenario in scenarios:
        after = (f"train/{scenario}/0",) if "train" in phases else ()
        if "eval" in phases:
            jobs += [Job("eval", scenario, (e,), after) for e in evaluations]
        for phase in ("baseline", *COMPARATOR_PHASES):
            if phase in phases:
                jobs += [Job(phase, scenario, (e,)) for e in evaluations]
    if "baseline" in phases:
        for scenario in profile.idm.scenarios:
            jobs += [Job("baseline", scenario, (e,)) for e in range(profile.idm.episodes)]
    return jobs


def _vehicles(profile: Profile, scenario: str) -> tuple[int, int]:
    """(vehicles, AVs) of a scenario on the profile's ring."""
    return vehicle_counts(*parse_scenario(scenario), profile.ring.lanes, profile.ring.length_m)


@dataclass
class Summary:
    episodes: int = 0
    skipped: int = 0
    rows: int = 0
    failures: list[str] = field(default_factory=list)


def run_sweep(
    profile: Profile, lake: Path, run: str, jobs: list[Job], executor: Executor
) -> Summary:
    """Run `jobs` on `executor` (collect.executors), showing the progress over simulated time
    (collect.progress: a bar on a terminal, log lines elsewhere)."""
    summary = Summary()
    total_s = sum(len(j.episodes) * profile.episode_s(j.phase) for j in jobs)
    done_s: dict[tuple[str, str, int], float] = {}
    display = progress_display(total_s)
    pending = {j.key: j for j in jobs}
    finished: set[str] = set()
    running = 0
    with executor:
        while pending or running:
            for key, job in list(pending.items()):
                if all(a in finished for a in job.after):
                    executor.submit(profile, lake, run, job)
                    running += 1
                    del pending[key]
            done = executor.wait(timeout_s=0.2)
            note = _drain(executor.progress(), done_s, profile)
            for job, results, error in done:
                running -= 1
                finished.add(job.key)
                if error is not None:  # a failed job is reported; the others go on
                    summary.failures.append(
                        f"{job.phase} {job.scenario} episode {job.episodes}: {error}"
                    )
                    for a in job.episodes:
                        done_s[(job.phase, job.scenario, a)] = profile.episode_s(job.phase)
                    continue
                for episode, result in zip(job.episodes, results, strict=True):
                    done_s[(job.phase, job.scenario, episode)] = profile.episode_s(job.phase)
                    if result is None:
                        summary.skipped += 1
                    else:
                        summary.episodes += 1
                        summary.rows += result["rows"]
            display.update(sum(done_s.values()), note)
    display.close()
    return summary


def _drain(reports: Iterable[tuple], done_s: dict, profile: Profile) -> str | None:
    """Count `reports` into `done_s`; the latest report from inside an episode, if any."""
    note = None
    for phase, scenario, episode, t in reports:
        done_s[(phase, scenario, episode)] = profile.episode_s(phase) if t is None else t
        if t is not None:
            note = episode_note(phase, scenario, episode, t)
    return note


def default_workers() -> int:
    return os.cpu_count() or 1
