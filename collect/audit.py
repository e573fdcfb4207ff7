"""The physics audit (`ringlake audit`): what SUMO does with lane changes, measured on the
simulator without learning, as one markdown table (docs/physics-audit.md).

For each scenario, on the evaluation seeds (`collect.seeds.eval_seed`), it runs
- the baseline (no control) on the profile's ring: lane changes per vehicle and episode by class
  after `sim.loading_s`, and the mean speeds every other row is compared with, seed for seed;
- the baseline on the ring cut into other numbers of edges (`CUTS`), once with the AVs'
  `lcStrategicLookahead` raised (an AV vType key: the HVs have no such key in `[control]`);
- a lane seeker under each request setting (`SETTINGS`): every AV asks via
  `collect.mdp.seek_lanes` at every control step with the mask off, so it asks wherever it would
  gain. Each request is booked with SUMO's verdict read before it (`vehicle.couldChangeLane`,
  `RingSim.sumo_verdicts`, which the mask would have applied) and its outcome in the coming
  step, which gives the mask's two figures: how many offered changes are carried out, and how
  many refused ones would have been.
Every run is its own SUMO, one after another in this process (libsumo holds one).
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from collect.mdp import lane_prospects, seek_lanes
from collect.profile import Profile, ProfileError, parse_scenario
from collect.scenario import AV, HV
from collect.seeds import eval_seed
from collect.sim import NO_ACTION, RingSim, StepState


@dataclass(frozen=True)
class RequestSetting:
    """How SUMO carries the seeker's requests out: `[control]` keys changed from the profile's."""

    name: str
    changes: tuple[tuple[str, Any], ...] = ()

    def control(self, profile: Profile) -> Profile:
        """The profile under this setting, with the mask off (the seeker asks regardless)."""
        control = dataclasses.replace(
            profile.control, **dict(self.changes), mask_unsafe_changes=False
        )
        return profile.with_overrides(control=control)


SETTINGS = (
    RequestSetting("today"),
    RequestSetting("assertive2", (("av_lc_assertive", 2.0),)),
    RequestSetting("mode512", (("lane_change_mode", 512),)),
    RequestSetting("mode1621", (("lane_change_mode", 1621),)),
    RequestSetting("request1s", (("request_s", 1.0),)),
)


@dataclass(frozen=True)
class Cut:
    """A ring cut into `sections` edges; `av_lookahead_m` > 0 sets the AVs' LC2013
    lcStrategicLookahead (0: SUMO's own)."""

    name: str
    sections: int
    av_lookahead_m: float = 0.0

    def ring(self, profile: Profile) -> Profile:
        ring = dataclasses.replace(profile.ring, sections=self.sections)
        control = dataclasses.replace(
            profile.control, av_lc_strategic_lookahead_m=self.av_lookahead_m
        )
        return profile.with_overrides(ring=ring, control=control)


CUTS = (
    Cut("e2", 2),
    Cut("e4", 4),
    Cut("e8", 8),
    Cut("e16", 16),
    Cut("e32", 32),
    Cut("e32look", 32, 3000.0),
)


@dataclass(frozen=True)
class Step:
    """One step of an audit run: the ring before it, the AVs' requests made for it (action per
    AV, None where they do not act) with SUMO's verdict on each change read before it (bool
    [len(agents), 3], columns keep, left, right), and the ring after it."""

    before: StepState
    asked: np.ndarray | None
    verdict: np.ndarray | None
    after: StepState


def baseline_steps(sim: RingSim, seed: int) -> Iterator[Step]:
    """A baseline episode (no control), step by step."""
    state = sim.reset(seed)
    while not sim.done:
        after = sim.step(None)
        yield Step(state, None, None, after)
        state = after


def seek_steps(sim: RingSim, seed: int) -> Iterator[Step]:
    """A lane seeker's episode, step by step: from the end of loading every AV asks for the
    adjacent lane `seek_lanes` picks among the lanes the ring's possible actions offer (all
    existing lanes, with the mask off), and SUMO's verdict on each change is read first."""
    profile = sim.profile
    control, ring = profile.control, profile.ring
    state = sim.reset(seed)
    while not sim.done:
        action = asked = verdict = None
        if state.possible is not None:
            verdict = sim.sumo_verdicts(state.lane)
            prospects = lane_prospects(
                state, sim.agents, ring.lanes, ring.length_m, control.sensing_radius_m
            )
            # two free lanes give inf - inf = NaN, which seek_lanes reads as no gain
            with np.errstate(invalid="ignore"):
                asked = seek_lanes(prospects, state.possible, control.seek_gain_mps)
            action = np.full(len(state.ids), NO_ACTION, np.int8)
            action[sim.agents] = asked
        after = sim.step(action)
        yield Step(state, asked, verdict, after)
        state = after


# the lane change a request asks for, by action (keep, left, right)
DIRECTION = np.array([0, 1, -1], np.int8)


@dataclass(frozen=True)
class Tally:
    """What one or more episodes of a run add up to, after `sim.loading_s`: counts, and sums of
    speeds [m/s] over vehicle-steps."""

    episodes: int = 0
    av_vehicles: int = 0  # vehicles of the class summed over episodes
    hv_vehicles: int = 0
    av_changes: int = 0
    hv_changes: int = 0
    av_speed_sum_mps: float = 0.0
    av_speed_n: int = 0
    hv_speed_sum_mps: float = 0.0
    hv_speed_n: int = 0
    requests: int = 0  # AV-steps asking for a change
    carried: int = 0  # of which the change was carried out in the coming step
    offered: int = 0  # requests couldChangeLane said yes to
    offered_carried: int = 0
    refused: int = 0  # requests couldChangeLane said no to
    refused_carried: int = 0

    def __add__(self, other: Tally) -> Tally:
        return Tally(
            **{
                f.name: getattr(self, f.name) + getattr(other, f.name)
                for f in dataclasses.fields(self)
            }
        )

    def changes_per_vehicle(self, cls: int) -> float:
        """Lane changes per vehicle of class `cls` per episode."""
        if cls == AV:
            return self.av_changes / self.av_vehicles if self.av_vehicles else float("nan")
        return self.hv_changes / self.hv_vehicles if self.hv_vehicles else float("nan")

    def mean_speed_mps(self, cls: int) -> float:
        """Mean speed over the class's vehicle-steps [m/s]."""
        total, n = (
            (self.av_speed_sum_mps, self.av_speed_n)
            if cls == AV
            else (self.hv_speed_sum_mps, self.hv_speed_n)
        )
        return total / n if n else float("nan")


def tally(steps: Iterator[Step], sim: RingSim) -> Tally:
    """An episode's figures from its steps (`baseline_steps` or `seek_steps`), counting the
    steps that end after `sim.loading_s`."""
    loading_s = sim.profile.sim.loading_s
    counts = dict.fromkeys(
        ("requests", "carried", "offered", "offered_carried", "refused", "refused_carried"), 0
    )
    av_changes = hv_changes = av_n = hv_n = 0
    av_speed = hv_speed = 0.0
    for step in steps:
        s = step.after
        if s.t <= loading_s:
            continue
        is_av = s.cls == AV
        changed = s.lane_change != 0
        av_changes += int(changed[is_av].sum())
        hv_changes += int(changed[~is_av].sum())
        av_speed += float(s.speed_mps[is_av].sum())
        hv_speed += float(s.speed_mps[~is_av].sum())
        av_n += int(is_av.sum())
        hv_n += int((~is_av).sum())
        if step.asked is None:
            continue
        asked = step.asked != 0
        rows = np.flatnonzero(asked)
        carried = s.lane_change[sim.agents[rows]] == DIRECTION[step.asked[rows]]
        said_yes = step.verdict[rows, step.asked[rows]]
        counts["requests"] += len(rows)
        counts["carried"] += int(carried.sum())
        counts["offered"] += int(said_yes.sum())
        counts["offered_carried"] += int((carried & said_yes).sum())
        counts["refused"] += int((~said_yes).sum())
        counts["refused_carried"] += int((carried & ~said_yes).sum())
    cls = sim.draws.cls
    return Tally(
        episodes=1,
        av_vehicles=int((cls == AV).sum()),
        hv_vehicles=int((cls == HV).sum()),
        av_changes=av_changes,
        hv_changes=hv_changes,
        av_speed_sum_mps=av_speed,
        av_speed_n=av_n,
        hv_speed_sum_mps=hv_speed,
        hv_speed_n=hv_n,
        **counts,
    )


def baseline_tally(profile: Profile, scenario: str, seed: int) -> Tally:
    """One baseline episode's figures."""
    with RingSim(profile, scenario, profile.sim.sim_s, controlled=False) as sim:
        return tally(baseline_steps(sim, seed), sim)


def seek_tally(profile: Profile, scenario: str, seed: int) -> Tally:
    """One lane-seeker episode's figures (`profile` as `RequestSetting.control` makes it)."""
    with RingSim(profile, scenario, profile.sim.sim_s, controlled=True) as sim:
        return tally(seek_steps(sim, seed), sim)


@dataclass(frozen=True)
class Row:
    """One row of the audit table: a run of a scenario over the episodes, and the profile's
    own baseline on the same seeds it is compared with."""

    scenario: str
    run: str
    seeker: bool  # a seeker's run (requests booked), else a baseline
    tally: Tally
    reference: Tally  # the profile's baseline on the same seeds (this row's own, if it is it)
    is_reference: bool = False


def describe_cut(profile: Profile) -> str:
    ring, control = profile.ring, profile.control
    look = control.av_lc_strategic_lookahead_m
    return f"baseline, {ring.sections} edges" + (f", AV lookahead {look:g} m" if look else "")


def describe_setting(setting: RequestSetting, profile: Profile) -> str:
    c = setting.control(profile).control
    return (
        f"seek {setting.name}: mode {c.lane_change_mode}, lcAssertive {c.av_lc_assertive:g}, "
        f"request {c.request_s:g} s"
    )


def audit(
    profile: Profile,
    scenarios: tuple[str, ...],
    episodes: int,
    settings: tuple[RequestSetting, ...],
    cuts: tuple[Cut, ...],
    progress: TextIO,
) -> list[Row]:
    """The audit's rows, scenario by scenario: the profile's baseline, the other cuts (a cut
    that is the profile's own ring is its baseline, not run twice), the seeker's settings."""
    own = (profile.ring.sections, profile.control.av_lc_strategic_lookahead_m)
    cuts = tuple(c for c in cuts if (c.sections, c.av_lookahead_m) != own)
    runs = [("baseline", describe_cut(profile), profile)]
    runs += [("baseline", describe_cut(c.ring(profile)), c.ring(profile)) for c in cuts]
    runs += [("seek", describe_setting(s, profile), s.control(profile)) for s in settings]
    total, done, t0 = len(scenarios) * episodes * len(runs), 0, time.perf_counter()
    rows = []
    for scenario in scenarios:
        tallies = [Tally()] * len(runs)
        for episode in range(episodes):
            seed = eval_seed(profile, episode)
            for k, (kind, label, p) in enumerate(runs):
                run = baseline_tally if kind == "baseline" else seek_tally
                tallies[k] = tallies[k] + run(p, scenario, seed)
                done += 1
                print(
                    f"audit: {done}/{total} runs, {scenario} episode {episode} {label}, "
                    f"{time.perf_counter() - t0:.0f} s",
                    file=progress,
                    flush=True,
                )
        rows += [
            Row(scenario, label, kind == "seek", t, tallies[0], is_reference=k == 0)
            for k, ((kind, label, _), t) in enumerate(zip(runs, tallies, strict=True))
        ]
    return rows


COLUMNS = (
    "scenario",
    "run",
    "AV changes/veh",
    "HV changes/veh",
    "AV / HV speed m/s",
    "AV speed Δ %",
    "HV speed Δ %",
    "requests/AV",
    "carried out %",
    "offered: carried out %",
    "refused: carried out %",
)


def _share(part: int, whole: int) -> str:
    """A percentage with the count it is of, `0.85 (12,345)`; a dash where there is none."""
    return f"{100 * part / whole:.2f} ({whole:,})" if whole else "–"


def _delta(value: float, reference: float) -> str:
    return f"{100 * (value / reference - 1):+.1f}"


def cells(row: Row) -> list[str]:
    t, ref, is_reference = row.tally, row.reference, row.is_reference
    seeker = row.seeker and t.av_vehicles > 0
    speeds = f"{t.mean_speed_mps(AV):.2f} / {t.mean_speed_mps(HV):.2f}"
    return [
        row.scenario,
        row.run,
        f"{t.changes_per_vehicle(AV):.2f}",
        f"{t.changes_per_vehicle(HV):.2f}",
        speeds,
        "–" if is_reference else _delta(t.mean_speed_mps(AV), ref.mean_speed_mps(AV)),
        "–" if is_reference else _delta(t.mean_speed_mps(HV), ref.mean_speed_mps(HV)),
        f"{t.requests / t.av_vehicles:.1f}" if seeker else "–",
        _share(t.carried, t.requests) if seeker else "–",
        _share(t.offered_carried, t.offered) if seeker else "–",
        _share(t.refused_carried, t.refused) if seeker else "–",
    ]


def markdown(rows: list[Row], command: str, preamble: str) -> str:
    """The audit table, under the command that made it and a line on what ran."""
    lines = [
        f"`{command}`",
        "",
        preamble,
        "",
        "| " + " | ".join(COLUMNS) + " |",
        "| " + " | ".join("---" for _ in COLUMNS) + " |",
    ]
    lines += ["| " + " | ".join(cells(r)) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def _pick(names: str | None, known: tuple, option: str) -> tuple:
    """The named items of `known` (all if `names` is None), in the order given."""
    if names is None:
        return known
    by_name = {k.name: k for k in known}
    picked = tuple(n.strip() for n in names.split(","))
    for name in picked:
        if name not in by_name:
            raise ProfileError(f"{option}: {name!r} is unknown; allowed: {', '.join(by_name)}")
    if len(set(picked)) != len(picked):
        raise ProfileError(f"{option} {names!r}: must not repeat a name")
    return tuple(by_name[n] for n in picked)


def prepare(
    profile: Profile,
    scenarios: str | None,
    episodes: int,
    sim_s: float | None,
    settings: str | None,
    cuts: str | None,
    out: str | None,
) -> tuple[Profile, tuple[str, ...], tuple[RequestSetting, ...], tuple[Cut, ...]]:
    """The audit's inputs, checked before anything runs or is written; ProfileError (one line
    naming the option) where one cannot be used."""
    names = profile.scenarios
    if scenarios is not None:
        names = tuple(s.strip() for s in scenarios.split(","))
        for name in names:
            parse_scenario(name)
    if episodes < 1:
        raise ProfileError(f"--episodes {episodes}: must be at least 1")
    if sim_s is not None:
        if not profile.sim.loading_s < sim_s <= 100_000:
            raise ProfileError(
                f"--sim-s {sim_s:g}: must be more than the loading period "
                f"({profile.sim.loading_s:g} s) and at most 100000"
            )
        try:
            profile = profile.with_overrides(sim=dataclasses.replace(profile.sim, sim_s=sim_s))
        except ProfileError as e:
            raise ProfileError(f"--sim-s {sim_s:g}: {e}") from None
    profile = profile.with_overrides(scenarios=names)
    if out is not None:
        path = Path(out)
        if path.is_dir() or not path.parent.is_dir():
            raise ProfileError(f"--out {out}: must be a file in an existing folder")
    return profile, names, _pick(settings, SETTINGS, "--settings"), _pick(cuts, CUTS, "--cuts")


def write_atomically(path: Path, text: str) -> None:
    """`text` into `path`, complete or not at all (a rename)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    tmp.replace(path)


def run(
    profile: Profile,
    scenarios: tuple[str, ...],
    episodes: int,
    settings: tuple[RequestSetting, ...],
    cuts: tuple[Cut, ...],
    command: str,
    out: str | None,
) -> str:
    """Run the audit and return its table (also written to `out`); progress on stderr."""
    rows = audit(profile, scenarios, episodes, settings, cuts, sys.stderr)
    preamble = (
        f"Profile {profile.name}, {episodes} episode(s) of {profile.sim.sim_s:g} s per scenario "
        f"on the evaluation seeds {eval_seed(profile, 0)}–{eval_seed(profile, episodes - 1)}, "
        f"counted after the "
        f"{profile.sim.loading_s:g} s loading period; speed Δ against the first (baseline) row "
        "of the scenario on the same seeds; carried-out shares are of requests (their count in "
        "brackets), offered/refused by couldChangeLane read before the request."
    )
    text = markdown(rows, command, preamble)
    if out is not None:
        write_atomically(Path(out), text)
    return text
