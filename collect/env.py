"""The ring for your own agents: a PettingZoo `ParallelEnv` and a Gymnasium single-agent wrapper.

Both are thin wrappers over the built-in loop of an episode's steps (`collect.train.EpisodeSteps`
over `collect.sim.RingSim`: the loop of training, evaluation and re-simulation, suspended at each
control step until the agents' actions come), with the built-in agents' observations, action
masks and rewards (`collect.dqn.observe`): one agent per AV,
`av_0`, `av_1`, ... in the order of the AVs' vehicle indices (the AV count is fixed by the
scenario, so `possible_agents` is known before `reset`).

Timing, as in `collect.train`:
- `reset(seed)` starts SUMO, runs the loading period (no actions: the AVs drive with SUMO's own
  lane changing) and returns the observations of the first control step (t = `sim.loading_s`);
  every agent is present from then on, none leaves early;
- `step(actions)` requests each AV's lane change (0 keep, 1 left, 2 right), advances one step and
  returns the new observations and each AV's reward for the step (`w_speed`·speed -
  `w_lane_change` if its lane change completed in the step); `infos[agent]` holds the possible
  actions of the new state (`action_mask`, int8) and the reward's parts;
- the episode ends by its time limit (the phase's `sim_s`): every agent is truncated, none
  terminated. An impossible action (masked: left from the leftmost lane, right from lane 0) is
  carried out, and recorded, as keep.

Recording (`lake=`, `run=`, `policy=`): each completed episode is committed through the lake's
`EpisodeWriter` with the built-in rows (`action`/`reward` on the AVs' rows from the first control
step on; the last row's action is keep, as the built-in's last action, it is never carried out);
an evaluation episode gets its baseline twin (no control, same seed). The run's profile snapshot
carries the policy's name under `policy` (docs/env.md). libsumo holds one simulation per
process: one episode at a time per process, whichever environment object runs it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import pyarrow.parquet as pq
from gymnasium import spaces
from pettingzoo import ParallelEnv

from collect.dqn import random_valid, reward_parts
from collect.network import network_xml
from collect.profile import Profile, check_name, load_profile, parse_scenario, vehicle_counts
from collect.scenario import AV
from collect.seeds import eval_seed, train_seed
from collect.sim import ACTION_KEEP, N_ACTIONS, RingSim, StepState
from collect.steps import StepRows, vehicles_table
from collect.train import EpisodeSteps, _record, play_evaluation
from lake.schema import NETWORK_FILE
from lake.writer import EpisodeWriter, episode_file, is_committed, write_run

STATE_FEATURES = 4  # per vehicle in `state()`: position, lane, speed, class
ENV_PHASES = ("train", "eval")  # the phases an environment's episodes are recorded as
POLICY_KEY = "policy"  # the run profile snapshot's key naming the policy that drove the AVs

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


class _Episode:
    """The episode under way: the built-in loop over its steps (`collect.train.EpisodeSteps`,
    suspended at each control step until the agents' actions come), its rows, and where
    recording, its writer."""

    def __init__(self, sim: RingSim, state: StepState, episode: int, seed: int,
                 writer: EpisodeWriter | None) -> None:  # fmt: skip
        self.seed, self.wall0, self.writer = seed, time.perf_counter(), writer
        self.rows = StepRows(sim.draws.cls, episode, sim.profile.lake.row_group_rows)
        write = _discard if writer is None else writer.write_steps
        self.steps = EpisodeSteps(sim, state, self.rows, write)
        self._decisions = iter(self.steps)
        self.total_reward = 0.0

    def next(self, chosen: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The AVs' actions at the step last yielded (None before the first), the episode on
        to its next control step; that step's (states, possible actions, rewards)."""
        if chosen is not None:
            self.steps.act(chosen)
        decision = next(self._decisions)
        self.total_reward += float(decision[2].sum())
        return decision

    def finish(self, chosen: np.ndarray) -> None:
        """The last state's actions (never carried out): its rows, the episode's last batch."""
        self.steps.act(chosen)
        for _ in self._decisions:
            raise RuntimeError("the episode went on after its time limit")

    def close(self) -> None:
        self._decisions.close()


def _discard(batch: object) -> None:
    """Where the rows of an episode that is not recorded go."""


class RingEnv(ParallelEnv):
    """The ring as a PettingZoo parallel environment: one agent per AV of `scenario`.

    `profile` is a Profile or a profile name; `phase` ("train" or "eval") sets the episode length
    (`train.sim_s` or `sim.sim_s`), the default seeds (the built-in seed of the phase's next
    episode when `reset` is given none) and, when recording, the phase the episodes go to.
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
    ) -> None:
        self.profile = profile = load_profile(profile) if isinstance(profile, str) else profile
        self.scenario = scenario = scenario or profile.scenarios[0]
        density, share = parse_scenario(scenario)
        if phase not in ENV_PHASES:
            raise ValueError(f"phase {phase!r}: must be one of {', '.join(ENV_PHASES)}")
        n, n_av = vehicle_counts(density, share, profile.ring.lanes, profile.ring.length_m)
        if n_av == 0:
            raise ValueError(f"scenario {scenario!r} has no AVs, so no agents")
        self.phase = phase
        self.possible_agents = [agent_name(k) for k in range(n_av)]
        self.agents: list[str] = []
        self.render_mode = None
        self._observation_space = spaces.Box(-np.inf, np.inf, (profile.dqn.state_size,), np.float32)
        self._action_space = spaces.Discrete(N_ACTIONS)
        self.state_space = spaces.Box(-1.0, np.inf, (STATE_FEATURES * n,), np.float32)
        self.sim = RingSim(profile, scenario, profile.episode_s(phase), controlled=True)
        self.episode = -1  # the current episode's number (its lake episode when recording)
        self.episode_seed: int | None = None  # the current episode's seed
        self._obs: Observation | None = None
        self._state: StepState | None = None
        self._episode: _Episode | None = None
        self.lake, self.run, self.policy, self.baselines = None, run, policy, baselines
        if lake is not None:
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
        `dqn.speed_scale_mps`, +1 AV or -1 HV; float32 [4 · vehicles]."""
        s, ring = self._state, self.profile.ring
        if s is None:
            raise RuntimeError("state() before reset()")
        features = (
            s.pos_m / ring.length_m,
            s.lane / max(ring.lanes - 1, 1),
            s.speed_mps / self.profile.dqn.speed_scale_mps,
            np.where(s.cls == AV, 1.0, -1.0),
        )
        return np.stack(features, axis=1).astype(np.float32).ravel()

    # -- the array form (agent order), which the dict form and the Gymnasium wrapper use
    def reset_arrays(self, seed: int | None = None) -> Observation:
        """Start an episode, run its loading period; the first control step's observation."""
        self._abort()
        self.episode = self._next_episode()
        self.episode_seed = self._default_seed(self.episode) if seed is None else int(seed)
        if self.lake is not None and self.phase == "eval" and self.baselines:
            self._record_baseline_twin()  # before this episode's SUMO starts: one per process
        state = self.sim.reset(self.episode_seed)
        writer = None
        if self.lake is not None:
            level = self.profile.lake.compression_level
            writer = EpisodeWriter(self.lake, self.run, self.phase, self.scenario, self.episode,
                                   level)  # fmt: skip
        self._episode = _Episode(self.sim, state, self.episode, self.episode_seed, writer)
        try:  # the loading period (no actions, no agents yet), up to the first control step
            return self._observe(self._episode.next(None))
        except BaseException:
            self._abort()
            raise

    def step_arrays(self, actions: np.ndarray) -> Observation:
        """Carry out one action per AV (agent order) for one step; the next observation."""
        obs, sim = self._obs, self.sim
        if obs is None or obs.truncated:
            raise RuntimeError("step() outside an episode: call reset() first")
        chosen = np.asarray(actions)
        if chosen.shape != (len(sim.agents),) or not np.isin(chosen, (0, 1, 2)).all():
            raise ValueError(
                f"actions: must be {len(sim.agents)} values in 0 (keep), 1 (left), 2 (right)"
            )
        # an impossible lane change is a keep: the lane does not exist
        chosen = np.where(obs.mask[np.arange(len(chosen)), chosen], chosen, ACTION_KEEP)
        try:
            return self._observe(self._episode.next(chosen.astype(np.int8)))
        except BaseException:
            self._abort()
            raise

    def _observe(self, decision: tuple[np.ndarray, np.ndarray, np.ndarray]) -> Observation:
        sim, cfg = self.sim, self.profile.dqn
        states, mask, r = decision
        self._state = state = self._episode.steps.state
        parts = reward_parts(state.speed_mps[sim.agents], state.lane_change[sim.agents], cfg)
        self._obs = Observation(state.t, states, mask, r, parts, sim.done)
        if sim.done:
            self._finish()
        return self._obs

    def _finish(self) -> None:
        """The episode's end: its last rows (their action keep), the commit if recording, SUMO
        freed."""
        episode, sim = self._episode, self.sim
        episode.finish(np.full(len(sim.agents), ACTION_KEEP, np.int8))
        if episode.writer is not None:
            record = _record(self.profile, self.phase, sim, episode.seed, episode.rows,
                             episode.wall0)  # fmt: skip
            record["total_reward"] = episode.total_reward
            episode.writer.commit(vehicles_table(sim.draws, sim.ids, self.episode), record)
        self._episode = None
        sim.close()

    def _abort(self) -> None:
        """Drop an unfinished episode (nothing of a recording becomes visible) and free SUMO."""
        if self._episode is not None:
            self._episode.close()
            if self._episode.writer is not None:
                self._episode.writer.abort()
            self._episode = None
        self.sim.close()

    def _next_episode(self) -> int:
        e = self.episode + 1
        if self.lake is not None:  # recording appends after the committed episodes
            while is_committed(self.lake, self.run, self.phase, self.scenario, e):
                e += 1
        return e

    def _default_seed(self, episode: int) -> int:
        """The built-in seed of the phase's episode (an evaluation's is its baseline twin's)."""
        if self.phase == "eval":
            return eval_seed(self.profile, episode)
        return train_seed(self.profile, episode)

    def _record_baseline_twin(self) -> None:
        """The baseline (no control) episode of the same number and seed, as the built-in's."""
        lake, run, scenario, e, seed = (
            self.lake,
            self.run,
            self.scenario,
            self.episode,
            self.episode_seed,
        )
        if is_committed(lake, run, "baseline", scenario, e):
            path = episode_file(lake, "episodes", run, "baseline", scenario, e)
            twin_seed = pq.read_table(path, columns=["seed"])["seed"][0].as_py()
            if twin_seed != seed:
                raise ValueError(
                    f"eval {scenario} episode {e}: seed {seed} differs from its committed "
                    f"baseline twin's {twin_seed}; reset with that seed or use another run"
                )
            return
        wall0 = time.perf_counter()
        with EpisodeWriter(
            lake, run, "baseline", scenario, e, self.profile.lake.compression_level
        ) as w:
            sim, rows, _ = play_evaluation(self.profile, scenario, e, seed, None, w.write_steps)
            record = _record(self.profile, "baseline", sim, seed, rows, wall0)
            w.commit(vehicles_table(sim.draws, sim.ids, e), record)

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
        agents, sim = self.possible_agents, self.sim
        mask = obs.mask.astype(np.int8)
        observations = {a: obs.states[k] for k, a in enumerate(agents)}
        rewards = {a: float(obs.reward[k]) for k, a in enumerate(agents)}
        terminations = dict.fromkeys(agents, False)
        truncations = dict.fromkeys(agents, obs.truncated)
        infos = {
            a: {
                "action_mask": mask[k],
                "veh": int(sim.agents[k]),
                "t": obs.t,
                "reward_parts": {name: float(part[k]) for name, part in obs.parts.items()},
            }
            for k, a in enumerate(agents)
        }
        return observations, rewards, terminations, truncations, infos

    def close(self) -> None:
        self._abort()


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
        return self._obs.states[self.agent], self._info()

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
        return obs.states[k], float(obs.reward[k]), False, obs.truncated, self._info()

    def action_masks(self) -> np.ndarray:
        return self._obs.mask[self.agent]

    def _info(self) -> dict[str, Any]:
        obs, k = self._obs, self.agent
        return {
            "action_mask": obs.mask[k].astype(np.int8),
            "veh": int(self.ring.sim.agents[k]),
            "t": obs.t,
            "reward_parts": {name: float(part[k]) for name, part in obs.parts.items()},
        }

    def close(self) -> None:
        self.ring.close()
