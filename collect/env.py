"""The ring as an environment: the one object through which every policy drives the AVs.

`RingEnv`'s array API (`reset_arrays`, `step_arrays`) is what the built-in DQN's loop
(`collect.train`) drives, and what the PettingZoo `ParallelEnv` (the dict API of the same
class) and the Gymnasium single-agent wrapper `RingGymEnv` wrap for outside agents; so an
outside agent sees, by construction, what the built-in DQN sees. One agent per AV, `av_0`,
`av_1`, ... in the order of the AVs' vehicle indices (the AV count is fixed by the scenario,
so `possible_agents` is known before `reset`). The decision problem is the profile's
`[control]` section: observations and rewards (`collect.mdp`), the possible actions and how
SUMO carries a request out (`collect.sim`).

Timing:
- `reset(seed)` starts SUMO, runs the loading period (no actions: the AVs drive with SUMO's own
  lane changing) and returns the observations of the first control step (t = `sim.loading_s`);
  every agent is present from then on, none leaves early. In a `baseline` episode (no control)
  `reset` runs the whole episode and returns it truncated, with no observations;
- `step(actions)` requests each AV's lane change (0 keep, 1 left, 2 right), advances one step and
  returns the new observations and each AV's reward for the step (`w_speed`·speed -
  `w_lane_change` if its lane change completed in the step); `infos[agent]` holds the possible
  actions of the new state (`action_mask`, int8) and the reward's parts;
- the episode ends by its time limit (the phase's `sim_s`): every agent is truncated, none
  terminated. An impossible action (masked) is carried out, and recorded, as keep.

Rows: every vehicle every step, from the first step after insertion (`collect.steps.StepRows`),
`action`/`reward` on the AVs' rows from the first control step on; the last row's action is
keep (never carried out). They go where `reset_arrays(write=...)` says (the built-in loop's
writer), or, when the environment records itself (`lake=`, `run=`, `policy=`), into the lake:
each completed episode is committed through the lake's `EpisodeWriter`, and an evaluation
episode gets its baseline twin (no control, same seed). The run's profile snapshot carries the
policy's name under `policy` (docs/env.md).

libsumo holds one simulation per process. With `process="auto"` (the default) an environment
runs its simulation in this process when libsumo is free here, and otherwise (another
environment's episode is live) in a spawned process of its own (`collect.sim.ProcessSim`), so
that two environments stepped alternately, or SB3's `DummyVecEnv`, see what each would see
alone; `process=True` always runs it in a process of its own, `process=False` never (a busy
libsumo then raises `collect.sim.SimulationBusy`). The twins an evaluation episode records run
in this process before its own episode starts, under the same rule.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import gymnasium
import numpy as np
import pyarrow as pa
from gymnasium import spaces
from pettingzoo import ParallelEnv

from collect.mdp import (
    fastest_mps,
    observation_bounds,
    observe,
    random_valid,
    state_reward_parts,
)
from collect.network import network_xml
from collect.profile import Profile, check_name, load_profile, parse_scenario, vehicle_counts
from collect.scenario import AV
from collect.seeds import eval_seed, train_seed
from collect.sim import (
    ACTION_KEEP,
    N_ACTIONS,
    NO_ACTION,
    ProcessSim,
    RingSim,
    StepState,
    simulation_holder,
)
from collect.steps import StepRows, vehicles_table
from lake import read
from lake.schema import COMPARATOR_PHASES, NETWORK_FILE, PHASES
from lake.writer import EpisodeWriter, is_committed, write_run

STATE_FEATURES = 4  # per vehicle in `state()`: position, lane, speed, class
ENV_PHASES = ("train", "eval")  # the phases an environment that records itself records as
# The reward an agent receives: float32, the very value the lake's `reward` column holds on the
# row of the state it arrives at and the built-in replay buffer stores (docs/agents.md)
REWARD_DTYPE = np.float32
# plays one comparator twin (profile, lake, run, phase, scenario, episode, seed) into the lake
TwinRecorder = Callable[[Profile, Path, str, str, str, int, int], None]
POLICY_KEY = "policy"  # the run profile snapshot's key naming the policy that drove the AVs
PROGRESS_EVERY_S = 50.0  # simulated seconds between progress reports

# (episode, simulated time [s], None once the episode is committed)
Progress = Callable[[int, float | None], None]
# A scripted policy for the AVs: (states float32 [m, state_size], possible actions bool [m, 3])
# -> actions [m] (0 keep, 1 left, 2 right).
Scripted = Callable[[np.ndarray, np.ndarray], np.ndarray]


def agent_name(k: int) -> str:
    """The agent of the `k`-th AV (by vehicle index)."""
    return f"av_{k}"


@dataclass
class Observation:
    """What the AVs see at a control step, one row per AV (agent order)."""

    t: float  # [s]
    states: np.ndarray  # float32 [m, state_size]
    mask: np.ndarray  # bool [m, 3], the possible actions
    reward: np.ndarray  # float64 [m], received for the step that ended at t
    parts: dict[str, np.ndarray]  # the reward's parts, keyed like the profile's weights
    truncated: bool  # the episode's time limit is reached
    veh: np.ndarray  # int64 [m], each AV's vehicle index
    fleet: np.ndarray  # int8 [m], each AV's fleet code (`vehicles.fleet`)
    ring: StepState  # the whole ring at t, for scripted drivers that read it


@dataclass
class Finished:
    """A completed episode, ready to commit: its `episodes` columns (the learning ones null) and
    its `vehicles` rows."""

    record: dict[str, Any]
    vehicles: pa.Table


def _discard(batch: object) -> None:
    """Where the rows of an episode that is not recorded go."""


def _actions_in_range(chosen: np.ndarray) -> bool:
    """Whether every action is an integer 0 (keep), 1 (left) or 2 (right); two reductions, a
    quarter of `np.isin`'s cost on every step."""
    if not np.issubdtype(chosen.dtype, np.integer):
        return bool(np.isin(chosen, (0, 1, 2)).all())  # e.g. floats 1.0: whole values only
    return chosen.size == 0 or (int(chosen.min()) >= 0 and int(chosen.max()) <= 2)


class RingEnv(ParallelEnv):
    """The ring as a PettingZoo parallel environment: one agent per AV of `scenario`.

    `profile` is a Profile or a profile name; `phase` (one of the lake's phases) sets the episode
    length (`train.sim_s` in `train`, `sim.sim_s` otherwise), the default seeds (the built-in seed
    of the phase's next episode when `reset` is given none), whether the AVs are controlled (not
    in `baseline`) and, when recording, the phase the episodes go to (`train` or `eval`).
    `progress(episode, t)` is called every PROGRESS_EVERY_S simulated seconds. `process`: where
    the simulation runs ("auto": here while libsumo is free here, else in a process of its own;
    True: in a process of its own; False: here, or `SimulationBusy`).
    """

    metadata = {"name": "ringlake_ring_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(
        self,
        profile: Profile | str = "smoke",
        scenario: str | None = None,
        phase: str = "eval",
        *,
        lake: Path | str | None = None,
        run: str | None = None,
        policy: str | None = None,
        baselines: bool = True,
        twins: TwinRecorder | None = None,
        progress: Progress | None = None,
        process: bool | Literal["auto"] = "auto",
    ) -> None:
        if process not in (True, False, "auto"):
            raise ValueError(f"process {process!r}: must be 'auto', True or False")
        self.profile = profile = load_profile(profile) if isinstance(profile, str) else profile
        self.scenario = scenario = scenario or profile.scenarios[0]
        density, share = parse_scenario(scenario)
        if phase not in PHASES:
            raise ValueError(f"phase {phase!r}: must be one of {', '.join(PHASES)}")
        n, n_av = vehicle_counts(density, share, profile.ring.lanes, profile.ring.length_m)
        controlled = phase != "baseline"
        if n_av == 0 and controlled:
            raise ValueError(f"scenario {scenario!r} has no AVs, so no agents")
        self.phase, self.progress = phase, progress
        self.possible_agents = [agent_name(k) for k in range(n_av)]
        self.agents: list[str] = []
        self.render_mode = None
        state_shape = (profile.control.state_size,)
        low, high = observation_bounds(profile.control, profile.ring, profile.vehicles)
        self._observation_space = spaces.Box(low, high, state_shape, np.float32)
        self._action_space = spaces.Discrete(N_ACTIONS)
        top = max(
            1.0, fastest_mps(profile.ring, profile.vehicles) / profile.control.speed_scale_mps
        )
        self.state_space = spaces.Box(-1.0, top, (STATE_FEATURES * n,), np.float32)
        self.process = process
        self._sim_args = (profile, scenario, profile.episode_s(phase), controlled)
        self.sim = (ProcessSim if process is True else RingSim)(*self._sim_args)
        self.episode = -1  # the current episode's number (its lake episode when recording)
        self.episode_seed: int | None = None  # the current episode's seed
        self._seeds: int | None = None  # the last seed given to reset, counted on by those after
        self.finished: Finished | None = None  # the last episode, once truncated
        self.total_reward = 0.0  # the AVs' rewards summed over the episode's control steps
        self._obs: Observation | None = None
        self._rows: StepRows | None = None
        self._write: Callable[[pa.RecordBatch], None] = _discard
        self._writer: EpisodeWriter | None = None  # the environment's own, when recording
        self._wall0 = 0.0
        self.lake, self.run, self.policy, self.baselines = None, run, policy, baselines
        # the comparator twins an evaluation episode gets (the profile's comparator phases),
        # played by `twins` (the built-in loop's `collect.train.record_comparator_twins`, which
        # `ringlake.ring_v0` and the `ringlake/Ring-v0` id pass; the loop sits above this module)
        listed = tuple(p for p in profile.phases if p in COMPARATOR_PHASES)
        self.twins = twins
        self.comparators = listed if twins is not None else ()
        if lake is not None:
            if phase not in ENV_PHASES:
                raise ValueError(f"phase {phase!r}: recording is for {', '.join(ENV_PHASES)}")
            if run is None or policy is None:
                raise ValueError("recording into a lake needs run= and policy= (names)")
            check_name(run, "run")
            check_name(policy, "policy")
            self.lake = Path(lake)
            network = network_xml(profile.ring).encode()
            write_run(self.lake, run, run_snapshot(profile, policy), {NETWORK_FILE: network})

    # -- spaces: one object per environment, the same for every agent
    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_space

    def action_space(self, agent: str) -> spaces.Discrete:
        return self._action_space

    def state(self) -> np.ndarray:
        """The whole ring now, for a centralised critic (MAPPO): per vehicle in vehicle-index
        order, position along the ring / ring length, lane / (lanes - 1), speed /
        `control.speed_scale_mps`, +1 AV or -1 HV; float32 [4 · vehicles]."""
        if self._obs is None:
            raise RuntimeError("state() before reset()")
        s, ring = self._obs.ring, self.profile.ring
        features = (
            s.pos_m / ring.length_m,
            s.lane / max(ring.lanes - 1, 1),
            s.speed_mps / self.profile.control.speed_scale_mps,
            np.where(s.cls == AV, 1.0, -1.0),
        )
        return np.stack(features, axis=1).astype(np.float32).ravel()

    # -- the array form (agent order): the built-in loop's, and under the dict form and the
    # Gymnasium wrapper
    def reset_arrays(
        self,
        seed: int | None = None,
        *,
        episode: int | None = None,
        write: Callable[[pa.RecordBatch], None] | None = None,
    ) -> Observation:
        """Start an episode (number `episode`, by default the next), run its loading period;
        the first control step's observation. Its rows go to `write` (else, recording, to the
        lake; else nowhere)."""
        self._abort()
        self.episode = self._next_episode() if episode is None else episode
        if seed is not None:  # a given seed starts a sequence: the next unseeded reset, seed + 1
            self._seeds = int(seed)
        elif self._seeds is not None:
            self._seeds += 1
        self.episode_seed = self._default_seed(self.episode) if self._seeds is None else self._seeds
        if write is None and self.lake is not None:
            if self.phase == "eval" and self.baselines:
                self._record_baseline_twin()  # before this episode's SUMO starts: one per process
            if self.phase == "eval":
                self._record_comparator_twins()
            level = self.profile.lake.compression_level
            self._writer = EpisodeWriter(self.lake, self.run, self.phase, self.scenario,
                                         self.episode, level)  # fmt: skip
            write = self._writer.write_steps
        self._write = write or _discard
        self.finished, self.total_reward = None, 0.0
        self._wall0 = time.perf_counter()
        if self.process == "auto" and type(self.sim) is RingSim and simulation_holder() is not None:
            # another environment's episode is live in this process's libsumo: this one moves
            # to a process of its own, for the environment's life
            self.sim = ProcessSim(*self._sim_args)
        try:
            state = self.sim.reset(self.episode_seed)
            self._rows = StepRows(
                self.sim.draws.cls, self.episode, self.profile.lake.row_group_rows
            )
            while state.possible is None and not self.sim.done:  # loading: the AVs do not act
                self._append(state, None, None)
                state = self.sim.step(None)
            return self._observe(state)
        except BaseException:
            self._abort()
            raise

    def step_arrays(self, actions: np.ndarray) -> Observation:
        """Carry out one action per AV (agent order) for one step; the next observation."""
        obs, sim = self._obs, self.sim
        if obs is None or obs.truncated:
            raise RuntimeError("step() outside an episode: call reset() first")
        chosen = np.asarray(actions)
        if chosen.shape != (len(sim.agents),) or not _actions_in_range(chosen):
            raise ValueError(
                f"actions: must be {len(sim.agents)} values in 0 (keep), 1 (left), 2 (right)"
            )
        # an impossible lane change is a keep: the lane does not exist, or SUMO would refuse it
        chosen = np.where(obs.mask[np.arange(len(chosen)), chosen], chosen, ACTION_KEEP)
        try:
            action = self._append(obs.ring, chosen.astype(np.int8), obs.reward)
            return self._observe(sim.step(action))
        except BaseException:
            self._abort()
            raise

    def _append(
        self, state: StepState, chosen: np.ndarray | None, reward: np.ndarray | None
    ) -> np.ndarray | None:
        """The step's rows (the AVs' actions and rewards where they act); the actions spread
        over all vehicles (NO_ACTION for the rest), as the simulation takes them."""
        rows, sim = self._rows, self.sim
        action = rewards = None
        if chosen is not None:
            action = np.full(sim.draws.n, NO_ACTION, np.int8)
            rewards = np.full(sim.draws.n, np.nan, np.float32)
            action[sim.agents], rewards[sim.agents] = chosen, reward
        rows.append(state, action, rewards)
        if rows.full:
            self._write(rows.take())
        every = max(1, round(PROGRESS_EVERY_S / self.profile.sim.step_s))
        if self.progress is not None and sim.k % every == 0:
            self.progress(self.episode, state.t)
        return action

    def _observe(self, state: StepState) -> Observation:
        sim, control, ring = self.sim, self.profile.control, self.profile.ring
        agents = sim.agents
        if state.possible is None:  # an episode without control: run to its end
            self._append(state, None, None)
            self._obs = Observation(
                state.t, np.zeros((0, control.state_size), np.float32), np.zeros((0, 3), bool),
                np.zeros(0), {}, True, agents[:0], sim.draws.fleet[:0], state,
            )  # fmt: skip
            self._finish()
            return self._obs
        states, mask, r = observe(state, agents, control, ring.lanes, ring.length_m)
        parts = state_reward_parts(state, agents, control)
        self.total_reward += float(r.sum())
        self._obs = obs = Observation(
            state.t, states, mask, r, parts, sim.done, agents, sim.draws.fleet[agents], state
        )
        if sim.done:  # the last row: its action keep, never carried out
            self._append(state, np.full(len(agents), ACTION_KEEP, np.int8), r)
            self._finish()
        return obs

    def _finish(self) -> None:
        """The episode's end: its last rows, its record, the commit if the environment records
        itself; SUMO freed."""
        rows, sim = self._rows, self.sim
        if rows.used:
            self._write(rows.take())
        controlled = self.phase != "baseline"
        record = {
            "seed": self.episode_seed,
            "sim_s": self.profile.episode_s(self.phase),
            "step_s": self.profile.sim.step_s,
            "n_vehicles": sim.draws.n,
            "n_av": int((sim.draws.cls == AV).sum()),
            "lane_changes": rows.lane_changes,
            "wall_s": time.perf_counter() - self._wall0,
            "total_reward": self.total_reward if controlled else None,
            "mean_loss": None,
            "epsilon": None,
            "learning_rate": None,
            "checkpoint": None,
        }
        self.finished = Finished(record, vehicles_table(sim.draws, sim.ids, self.episode))
        sim.close()
        if self._writer is not None:
            writer, self._writer = self._writer, None
            writer.commit(self.finished.vehicles, self.finished.record)

    def _abort(self) -> None:
        """Drop an unfinished episode (nothing of a recording becomes visible) and free SUMO."""
        if self._writer is not None:
            self._writer.abort()
            self._writer = None
        self.sim.close()

    def _next_episode(self) -> int:
        e = self.episode + 1
        if self.lake is not None:  # recording appends after the committed episodes
            while is_committed(self.lake, self.run, self.phase, self.scenario, e):
                e += 1
        return e

    def _default_seed(self, episode: int) -> int:
        """The built-in seed of the phase's episode (an evaluation's is its baseline twin's)."""
        if self.phase == "train":
            return train_seed(self.profile, episode)
        return eval_seed(self.profile, episode)

    def _record_baseline_twin(self) -> None:
        """The baseline (no control) episode of the same number and seed, as the built-in's."""
        lake, run, scenario, e, seed = (
            self.lake, self.run, self.scenario, self.episode, self.episode_seed
        )  # fmt: skip
        committed = read.record(lake, run, "baseline", scenario, e)
        if committed is not None:
            if committed["seed"] != seed:
                raise ValueError(
                    f"eval {scenario} episode {e}: seed {seed} differs from its committed "
                    f"baseline twin's {committed['seed']}; reset with that seed or use another run"
                )
            return
        twin = RingEnv(self.profile, scenario, "baseline")
        level = self.profile.lake.compression_level
        try:
            with EpisodeWriter(lake, run, "baseline", scenario, e, level) as writer:
                twin.reset_arrays(seed, episode=e, write=writer.write_steps)
                writer.commit(twin.finished.vehicles, twin.finished.record)
        finally:
            twin.close()  # its process too, where libsumo was busy here

    def _record_comparator_twins(self) -> None:
        """The comparator episodes (`keep`, `random`, `seek`, those the profile lists) of the same
        number and seed, played by `twins` as `collect run` plays them, so that `policy_check`
        judges the environment's policy as it judges the built-in DQN."""
        if self.twins is None or not self.comparators:
            return
        for phase in self.comparators:
            committed = read.record(self.lake, self.run, phase, self.scenario, self.episode)
            if committed is not None:
                if committed["seed"] != self.episode_seed:
                    raise ValueError(
                        f"eval {self.scenario} episode {self.episode}: seed {self.episode_seed} "
                        f"differs from its committed {phase} twin's {committed['seed']}; reset "
                        "with that seed or use another run"
                    )
                continue
            self.twins(self.profile, self.lake, self.run, phase, self.scenario, self.episode,
                       self.episode_seed)  # fmt: skip

    # -- the PettingZoo API
    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        if seed is not None:
            self._action_space.seed(seed)
        obs = self.reset_arrays(seed)
        self.agents = self.possible_agents[:]
        observations, _, _, _, infos = self._dicts(obs)
        return observations, infos

    def step(self, actions: dict[str, int]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise RuntimeError("step() outside an episode: call reset() first")
        missing = [a for a in self.agents if a not in actions]
        unknown = [a for a in actions if a not in self.agents]
        if missing or unknown:
            raise ValueError(
                f"actions: one per live agent; missing {missing[:3]}, unknown {unknown[:3]}"
            )
        obs = self.step_arrays(np.array([int(actions[a]) for a in self.possible_agents]))
        out = self._dicts(obs)
        if obs.truncated:
            self.agents = []
        return out

    def _dicts(self, obs: Observation) -> tuple[dict, dict, dict, dict, dict]:
        agents = self.possible_agents
        observations = {a: obs.states[k] for k, a in enumerate(agents)}
        rewards = {
            a: float(r) for a, r in zip(agents, obs.reward.astype(REWARD_DTYPE), strict=True)
        }
        terminations = dict.fromkeys(agents, False)
        truncations = dict.fromkeys(agents, obs.truncated)
        infos = {a: agent_info(obs, k) for k, a in enumerate(agents)}
        return observations, rewards, terminations, truncations, infos

    def close(self) -> None:
        self._abort()
        if isinstance(self.sim, ProcessSim):
            self.sim.stop()


def agent_info(obs: Observation, k: int) -> dict[str, Any]:
    """The info of the `k`-th AV: its possible actions (int8), vehicle index, time, reward parts."""
    return {
        "action_mask": obs.mask[k].astype(np.int8),
        "veh": int(obs.veh[k]),
        "t": obs.t,
        "reward_parts": {name: float(part[k]) for name, part in obs.parts.items()},
    }


def run_snapshot(profile: Profile, policy: str) -> dict[str, Any]:
    """The profile snapshot of a run driven through the environment: the profile and, under
    `policy`, the name of the policy that drove the AVs (built-in runs have no such key)."""
    return profile.to_dict() | {POLICY_KEY: policy}


class RingGymEnv(gymnasium.Env):
    """One AV (`agent`, its index among the AVs) learns and acts; the other AVs are scripted.

    `others`: "keep" (never change lane), "random" (a uniformly random possible action, from
    the environment's `np_random`), or a callable (states [m, state_size], possible actions
    [m, 3]) -> actions [m] over all AVs (the learner's entry is ignored). The rest of the
    arguments are `RingEnv`'s (recording included). `action_masks()` gives the learner's
    possible actions (the convention of sb3-contrib's MaskablePPO).
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        profile: Profile | str = "smoke",
        scenario: str | None = None,
        phase: str = "eval",
        *,
        agent: int = 0,
        others: str | Scripted = "keep",
        **recording: Any,
    ) -> None:
        self.ring = RingEnv(profile, scenario, phase, **recording)
        m = len(self.ring.possible_agents)
        if not 0 <= agent < m:
            raise ValueError(f"agent {agent}: must be an AV index 0..{m - 1}")
        if not callable(others) and others not in ("keep", "random"):
            raise ValueError(f"others {others!r}: must be 'keep', 'random' or a callable")
        self.agent, self.others = agent, others
        self.observation_space = self.ring.observation_space(agent_name(agent))
        self.action_space = self.ring.action_space(agent_name(agent))
        self._obs: Observation | None = None

    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._obs = self.ring.reset_arrays(seed)
        return self._obs.states[self.agent], agent_info(self._obs, self.agent)

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs = self._obs
        if self.others == "keep":
            chosen = np.full(len(obs.mask), ACTION_KEEP, np.int64)
        elif self.others == "random":
            chosen = random_valid(obs.mask, self.np_random)
        else:
            chosen = np.asarray(self.others(obs.states, obs.mask), np.int64).copy()
        chosen[self.agent] = int(action)
        self._obs = obs = self.ring.step_arrays(chosen)
        k = self.agent
        r = float(REWARD_DTYPE(obs.reward[k]))
        return obs.states[k], r, False, obs.truncated, agent_info(obs, k)

    def action_masks(self) -> np.ndarray:
        return self._obs.mask[self.agent]

    def close(self) -> None:
        self.ring.close()
