"""Training and evaluation speed on `d70_av75`, and where the time goes (`-m bench.training`).

The production loops run as they are (`collect.train`), on the paper's profile cut to two
training episodes: the first acts at random and fills the buffer (98 AVs x 1100 transitions, more
than its 100,000 transitions), the second trains as mid-training does (an update every step,
epsilon near the middle of its decay), then one greedy evaluation episode and its baseline twin.
Speeds come from the episodes' own `wall_s`. Time shares are measured from outside the loop: the
bench wraps the simulation's `reset`/`step`, the state building (`observe`), the network
(`epsilon_greedy`, `update`) and the lake writes in timers for the run, then restores them.

Then the paper profile's projected wall time with each scenario priced at its own vehicle count
(`projection_figures`): on this machine's cores, and on RAY_NODES two-core Ray nodes with
`train.actors` = K per scenario where the cores exceed two per scenario (docs/benchmark.md).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import tempfile
import time
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path

import numpy as np

import collect.env
import collect.fleets
import collect.train
from bench.collector import sumo_run
from bench.record import figure, print_figures, record_figures
from collect.env import RingGymEnv
from collect.profile import Profile, load_profile
from collect.seeds import eval_seed
from collect.sim import RingSim
from collect.steps import StepRows
from collect.sweep import _vehicles
from collect.train import evaluation_episode, train_scenario
from lake import read
from lake.writer import EpisodeWriter

SCENARIO = "d70_av75"
PARTS = {  # share name: what is timed, as (object, attribute)
    "sumo": [(RingSim, "reset"), (RingSim, "step")],
    "states": [(collect.env, "observe")],
    "network": [(collect.fleets, "epsilon_greedy"), (collect.train, "update")],
    "lake_write": [
        (StepRows, "append"),
        (StepRows, "take"),
        (EpisodeWriter, "write_steps"),
        (EpisodeWriter, "commit"),
    ],
}


@dataclasses.dataclass
class Timings:
    spent: dict[str, float]  # seconds per part, since the latest episode started
    started: float = 0.0
    wall: float = 0.0  # seconds from the latest episode's start to the end of the block


@contextlib.contextmanager
def timed(parts: dict[str, list[tuple[object, str]]]) -> Iterator[Timings]:
    """Wrap each named callable in a timer for the block. Each episode's seeding
    (`seed_episode`) restarts the count, so the timings are those of the block's last episode."""
    timings = Timings(defaultdict(float), time.perf_counter())
    saved = []

    def wrap(owner: object, name: str, part: str | None) -> None:
        original = getattr(owner, name)
        saved.append((owner, name, original))

        def wrapper(*args, **kwargs):
            if part is None:  # a new episode
                timings.spent.clear()
                timings.started = time.perf_counter()
                return original(*args, **kwargs)
            t0 = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                timings.spent[part] += time.perf_counter() - t0

        setattr(owner, name, wrapper)

    for part, targets in parts.items():
        for owner, name in targets:
            wrap(owner, name, part)
    wrap(collect.train, "seed_episode", None)
    try:
        yield timings
    finally:
        timings.wall = time.perf_counter() - timings.started
        for owner, name, original in reversed(saved):
            setattr(owner, name, original)


# Fewer, larger TD updates at the same replay ratio (64 sampled transitions per step) and the
# same target sync per simulated step: a candidate for training throughput, measured beside the
# defaults (the paper fixes neither batch size nor update rate).
LARGER_BATCHES = {"batch_size": 256, "train_every_steps": 4, "target_sync_updates": 125}


def bench_profile(**dqn: float) -> Profile:
    paper = load_profile("paper")
    return paper.with_overrides(
        name="bench_training",
        scenarios=(SCENARIO,),
        phases=("train", "eval"),
        train=dataclasses.replace(paper.train, episodes=2, warmup_episodes=1),
        # episode 1 explores as the paper's episode 300 does (epsilon 0.37)
        dqn=dataclasses.replace(paper.dqn, epsilon_decay_episodes=1.0, **dqn),
    )


def larger_batch_figures(default_rate: float) -> list[dict]:
    """Training speed with LARGER_BATCHES against the defaults' (`default_rate`)."""
    profile = bench_profile(**LARGER_BATCHES)
    with tempfile.TemporaryDirectory(prefix="ringlake-bench-") as tmp:
        train_scenario(profile, Path(tmp), "bench", SCENARIO)
        rate = profile.n_steps("train") / _wall(Path(tmp), "train", 1)
    return [
        figure("train_steps_per_s_batch256_every4", rate, "sim-steps/s", default_rate, "-"),
    ]


def _wall(lake: Path, phase: str, episode: int, scenario: str = SCENARIO) -> float:
    return read.record(lake, "bench", phase, scenario, episode)["wall_s"]


GYM_SCENARIO = "d25_av50"  # the measurement: a random masked policy on the wrapper


def gym_env_figures() -> list[dict]:
    """`RingGymEnv` (one learner among random AVs) driven by a random masked policy through a
    whole evaluation episode, against bare SUMO on the same scenario and seed."""
    profile = load_profile("paper").with_overrides(scenarios=(GYM_SCENARIO,))
    seed = eval_seed(profile, 0)
    rng = np.random.default_rng(0)
    walls = []
    for _ in range(2):  # the faster of two: the load of other work only slows
        env = RingGymEnv(profile, GYM_SCENARIO, "eval", others="random")
        t0 = time.perf_counter()
        env.reset(seed=seed)
        truncated = False
        while not truncated:
            mask = env.action_masks()
            action = int(rng.choice(np.flatnonzero(mask)))
            _, _, _, truncated, _ = env.step(action)
        walls.append(time.perf_counter() - t0)
        env.close()
    with tempfile.TemporaryDirectory(prefix="ringlake-bench-") as tmp:
        bare = min(
            sumo_run(profile, seed, Path(tmp), fcd=False, scenario=GYM_SCENARIO)[0]
            for _ in range(3)
        )
    steps = profile.n_steps("eval")
    rate, bare_rate = steps / min(walls), steps / bare
    return [
        figure("gym_env_steps_per_s", rate, "sim-steps/s", bare_rate, "-"),
        figure("gym_env_vs_bare_sumo", rate / bare_rate, "ratio", 1.0, ">= 0.4"),
    ]


def training_figures() -> list[dict]:
    profile = bench_profile()
    with tempfile.TemporaryDirectory(prefix="ringlake-bench-") as tmp:
        lake = Path(tmp)
        with timed(PARTS) as train_timings:
            train_scenario(profile, lake, "bench", SCENARIO)
        with timed(PARTS) as eval_timings:
            evaluation_episode(profile, lake, "bench", "eval", SCENARIO, 0)
        train_wall, eval_wall = _wall(lake, "train", 1), _wall(lake, "eval", 0)
        # bare SUMO on the same episode (its own process, no recording): the speed limit
        bare_wall = min(
            sumo_run(profile, eval_seed(profile, 0), lake, fcd=False)[0] for _ in range(3)
        )
    train_rate = profile.n_steps("train") / train_wall
    eval_rate = profile.n_steps("eval") / eval_wall
    bare_rate = profile.n_steps("eval") / bare_wall
    figures = [
        figure("train_steps_per_s", train_rate, "sim-steps/s", eval_rate, "-"),
        figure("eval_steps_per_s", eval_rate, "sim-steps/s", train_rate, "-"),
        figure("train_vs_eval_steps", train_rate / eval_rate, "ratio", 1.0, "-"),
        figure("bare_sumo_steps_per_s", bare_rate, "sim-steps/s", eval_rate, "-"),
        figure("train_vs_bare_sumo", train_rate / bare_rate, "ratio", 1.0, ">= 0.3"),
        figure("eval_vs_bare_sumo", eval_rate / bare_rate, "ratio", 1.0, ">= 0.4"),
    ]
    for name, t in (("train", train_timings), ("eval", eval_timings)):
        for part in PARTS:
            figures.append(
                figure(f"{name}_share_{part}", t.spent[part] / t.wall, "share", 1.0, "-")
            )
    return figures


# --- The paper profile's projected wall time -------------------------------------------------
# Each of its scenarios is priced at its own vehicle count: a serial training episode, an actor's
# episode (acting only: an evaluation-like episode), the learner's updates of one episode (the
# serial episode less the actor's), an evaluation and a baseline episode, measured on the
# scenario at SHORT_S and scaled to the profile's lengths (the loading period at the baseline's
# cost per step, the controlled steps at their own). The sweep is then list-scheduled on the
# cores as collect.sweep plans it (trainings first, the most vehicles first, then the episodes
# that need no training; evaluations once their training ends), each job on the first free core.
SHORT_S = 300.0  # seconds simulated per measured episode (100 s loading + 200 s controlled)
REPEATS = 2  # measurements of each scenario's episodes
RAY_NODES = (1, 4, 12, 48)  # two-core Ray nodes
NODE_CORES = 2


@dataclasses.dataclass(frozen=True)
class EpisodeCosts:
    """Seconds per episode of one scenario at the paper's lengths."""

    train: float  # a serial (train.actors = 1) training episode
    act: float  # an actor's training episode (acting with fixed weights, no update)
    learn: float  # the learner's updates for one episode
    eval: float  # a greedy evaluation episode (and keep / random, priced alike)
    baseline: float


def scenario_costs(paper: Profile, scenario: str) -> EpisodeCosts:
    """Measure one scenario at SHORT_S (a warm-up episode filling the buffer, one training
    episode, one evaluation and its baseline twin; REPEATS times, the fastest of each) and
    scale to the paper's lengths."""
    short = paper.with_overrides(
        name="bench_projection",
        scenarios=(scenario,),
        phases=("train", "eval"),
        sim=dataclasses.replace(paper.sim, sim_s=SHORT_S),
        train=dataclasses.replace(paper.train, episodes=2, warmup_episodes=1, sim_s=SHORT_S),
        dqn=dataclasses.replace(paper.dqn, epsilon_decay_episodes=1.0),
    )
    walls: dict[str, float] = {}
    for _ in range(REPEATS):  # the fastest of each: the load of other work only slows
        with tempfile.TemporaryDirectory(prefix="ringlake-bench-") as tmp:
            lake = Path(tmp)
            train_scenario(short, lake, "bench", scenario)
            evaluation_episode(short, lake, "bench", "eval", scenario, 0)
            evaluation_episode(short, lake, "bench", "baseline", scenario, 0)
            for phase, episode in (("train", 1), ("eval", 0), ("baseline", 0)):
                wall = _wall(lake, phase, episode, scenario)
                walls[phase] = min(walls.get(phase, wall), wall)
    loading = paper.sim.loading_s
    per_step_base = walls["baseline"] / SHORT_S

    def scaled(wall: float, length_s: float) -> float:
        controlled = (wall - per_step_base * loading) / (SHORT_S - loading)
        return per_step_base * loading + controlled * (length_s - loading)

    train = scaled(walls["train"], paper.train.sim_s)
    act = scaled(walls["eval"], paper.train.sim_s)
    return EpisodeCosts(
        train=train,
        act=act,
        learn=max(train - act, 0.0),
        eval=scaled(walls["eval"], paper.sim.sim_s),
        baseline=per_step_base * paper.sim.sim_s,
    )


def projected_wall_s(
    paper: Profile, costs: dict[str, EpisodeCosts], idm: list[float], cores: int, actors: int
) -> float:
    """The sweep's wall time on `cores` with `actors` per training, list-scheduled."""
    free = [0.0] * cores  # when each core is next free

    def run(duration: float, ready: float, width: int = 1) -> float:
        free.sort()
        start = max(ready, free[width - 1])
        for i in range(width):
            free[i] = start + duration
        return start + duration

    rounds = -(-paper.train.episodes // actors)
    trained = {}
    order = sorted(paper.scenarios, key=lambda s: costs[s].train, reverse=True)
    for s in order:
        c = costs[s]
        if actors == 1:
            trained[s] = run(paper.train.episodes * c.train, 0.0)
        else:  # each round: the actors at once, then the learner's updates for all of them
            trained[s] = run(rounds * (c.act + actors * c.learn), 0.0, min(actors, cores))
    for s in paper.scenarios:
        for _ in range(paper.eval.episodes):
            run(costs[s].baseline, 0.0)
            run(costs[s].eval, 0.0)  # keep
            run(costs[s].eval, 0.0)  # random
    for duration in idm:
        run(duration, 0.0)
    for s in paper.scenarios:
        for _ in range(paper.eval.episodes):
            run(costs[s].eval, trained[s])
    return max(free)


def idm_costs(paper: Profile, costs: dict[str, EpisodeCosts]) -> list[float]:
    """The single-class rings' baseline episodes, priced by vehicle count (interpolated)."""
    counts = {s: _vehicles(paper, s)[0] for s in costs}
    xs = sorted(set(counts.values()))
    ys = [np.mean([costs[s].baseline for s in costs if counts[s] == n]) for n in xs]
    n_idm = [_vehicles(paper, s)[0] for s in paper.idm.scenarios for _ in range(paper.idm.episodes)]
    return [float(np.interp(n, xs, ys)) for n in n_idm]


def projection_figures() -> list[dict]:
    """The paper profile's projected wall time, here and on RAY_NODES two-core nodes."""
    paper = load_profile("paper")
    costs = {s: scenario_costs(paper, s) for s in paper.scenarios}
    idm = idm_costs(paper, costs)
    for s, c in costs.items():
        print(
            f"{s}: {_vehicles(paper, s)[0]} vehicles, seconds per episode: train {c.train:.1f}, "
            f"act {c.act:.1f}, learn {c.learn:.1f}, eval {c.eval:.1f}, baseline {c.baseline:.1f}"
        )
    here = os.cpu_count() or 1
    hours_here = projected_wall_s(paper, costs, idm, here, 1) / 3600
    figures = [figure("paper_profile_projected_wall_h", hours_here, "h", 6.0, "<= 6")]
    figures[0]["cores"] = here
    for nodes in RAY_NODES:
        k = ray_actors(paper, nodes)
        hours = projected_wall_s(paper, costs, idm, nodes * NODE_CORES, k) / 3600
        name = f"paper_profile_projected_wall_h_ray_{nodes}"
        figures.append(figure(name, hours, "h", hours_here, "-") | {"actors": k})
    return figures


def ray_actors(paper: Profile, nodes: int) -> int:
    """Actors per scenario on `nodes` two-core nodes: 1 while the cores do not exceed one per
    scenario's training plus as many for its other episodes; else the cores per scenario."""
    cores = nodes * NODE_CORES
    return cores // len(paper.scenarios) if cores > 2 * len(paper.scenarios) else 1


def main() -> None:
    figures = training_figures()
    figures += gym_env_figures()
    figures += larger_batch_figures(
        next(f["value"] for f in figures if f["name"] == "train_steps_per_s")
    )
    figures += projection_figures()
    print_figures(figures)
    record_figures(figures)


if __name__ == "__main__":
    main()
