"""Stable-Baselines3's DQN on the ring through the registry id, in a vectorised environment,
recorded into the lake and compared with the built-in DQN (docs/agents.md).

Training: `--envs` copies of `gymnasium.make("ringlake:ringlake/Ring-v0", ...)` in a
`SubprocVecEnv` (libsumo holds one simulation per process, so each copy lives in a spawned
process of its own), phase `train`: one AV (`agent` 0) learns among AVs that keep their lane.
Environment k's episodes take the built-in training seeds k, k + envs, k + 2·envs, ... (as the
built-in DQN's `train.actors = envs` would), so no two copies drive the same ring.

Evaluation: every AV drives by the trained network, greedily (parameter sharing, as the
built-in DQN's one network for all AVs), through `RingEnv` recording into the lake as run
`--run`, policy `sb3_dqn`: `eval.episodes` episodes on the built-in evaluation seeds, each
with its baseline and comparator (keep, random, seek) twins. Then the catalog, and the
comparison of point 1 (`ringlake compare`) against `--compare-with` (a run of the lake, e.g.
`repro` for the built-in DQN there; default: the example's own run, i.e. its comparators):

    python examples/sb3_ring.py --profile smoke --scenario d25_av50 --timesteps 2000 \\
        --lake data/lake --run sb3_smoke --compare-with smoke
    ringlake compare --lake data/lake --run sb3_smoke --run smoke
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import torch
from stable_baselines3 import DQN
from stable_baselines3.common.vec_env import SubprocVecEnv

from collect.env import RingEnv
from collect.profile import load_profile
from collect.seeds import train_seed
from lake.catalog import connect
from queries.run_compare import compare
from ringlake import ring_v0
from ringlake.__main__ import catalog

POLICY = "sb3_dqn"
ENV_ID = "ringlake:ringlake/Ring-v0"  # `module:id`: the subprocess imports ringlake to find it


class StridedSeeds(gymnasium.Wrapper):
    """Episode j of this copy (`rank` of `stride` copies) on the built-in training seed of
    episode rank + j·stride."""

    def __init__(self, env: gymnasium.Env, first: int, stride: int) -> None:
        super().__init__(env)
        self.next_seed, self.stride = first, stride

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> Any:
        seed, self.next_seed = self.next_seed, self.next_seed + self.stride
        return self.env.reset(seed=seed, options=options)


def make_env(profile: str, scenario: str, rank: int, stride: int) -> Any:
    """The factory of copy `rank`, run in its own process."""

    def build() -> gymnasium.Env:
        env = gymnasium.make(ENV_ID, profile=profile, scenario=scenario, phase="train")
        return StridedSeeds(env, train_seed(load_profile(profile), rank), stride)

    return build


def evaluate(model: DQN, env: RingEnv, episodes: int) -> list[float]:
    """Greedy episodes with every AV driving by `model`; each episode's mean reward per AV-step."""
    means = []
    for _ in range(episodes):
        obs, _ = env.reset()  # the built-in evaluation seed of the next episode
        rewards = []
        while env.agents:
            states = np.stack([obs[a] for a in env.agents])
            actions, _ = model.predict(states, deterministic=True)
            obs, r, _, _, _ = env.step(dict(zip(env.agents, map(int, actions), strict=True)))
            rewards.append(np.mean(list(r.values())))
        means.append(float(np.mean(rewards)))
    return means


def parser() -> argparse.ArgumentParser:
    """The argument parser of this example (`main` runs what it parses)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profile", default="smoke", help="a profile name (default smoke)")
    parser.add_argument("--scenario", default="d25_av50", help="default d25_av50")
    parser.add_argument("--timesteps", type=int, default=2000, help="SB3 steps (default 2000)")
    parser.add_argument("--envs", type=int, default=2, help="SubprocVecEnv copies (default 2)")
    parser.add_argument("--eval-episodes", type=int, help="default: the profile's eval.episodes")
    parser.add_argument("--lake", type=Path, default=Path("data/lake"))
    parser.add_argument("--run", default="sb3_smoke")
    parser.add_argument("--compare-with", help="a run of the lake (default: --run itself)")
    parser.add_argument("--seed", type=int, default=1)
    return parser


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = parser().parse_args(argv)

    profile = load_profile(args.profile)
    torch.set_num_threads(profile.dqn.torch_threads)  # as the built-in DQN: small nets, 2 cores
    t0 = time.perf_counter()
    factories = [make_env(args.profile, args.scenario, k, args.envs) for k in range(args.envs)]
    vec = SubprocVecEnv(factories, start_method="spawn")
    model = DQN(
        "MlpPolicy", vec, learning_starts=min(500, args.timesteps // 2), buffer_size=50_000,
        batch_size=64, train_freq=4, target_update_interval=500, exploration_fraction=0.5,
        policy_kwargs={"net_arch": [256, 128, 64]}, seed=args.seed, device="cpu", verbose=0,
    )  # fmt: skip
    model.learn(total_timesteps=args.timesteps)
    vec.close()
    env = ring_v0.parallel_env(  # with the keep, random and seek twins of each episode
        profile=profile,
        scenario=args.scenario,
        phase="eval",
        lake=args.lake,
        run=args.run,
        policy=POLICY,
    )
    means = evaluate(model, env, args.eval_episodes or profile.eval.episodes)
    env.close()
    catalog(str(args.lake))
    with connect(args.lake) as con:
        table = compare(con, [args.run, args.compare_with or args.run])
    rows = table.to_pylist()
    for r in rows:
        if r["cls"] == "AV":
            print(
                f"{args.run} eval vs {r['run_b']} {r['phase_b']} ({r['scenario']}, AVs, "
                f"{r['n_pairs']} seeds): speed {r['speed_diff_mps']:+.3f} m/s, reward "
                f"{r['reward_diff'] if r['reward_diff'] is not None else float('nan'):+.2f}"
            )
    result = {"eval_mean_reward": means, "compare": rows, "wall_s": time.perf_counter() - t0}
    print(f"{len(means)} eval episode(s); {result['wall_s']:.1f} s wall; run {args.run!r}")
    return result


if __name__ == "__main__":
    main()
