"""A tiny CleanRL-style PPO on the ring through `collect.env.RingEnv` (PettingZoo), into the lake.

Every AV is an agent of one shared actor-critic (parameter sharing, as the built-in DQN shares
its network); actions are sampled from a masked categorical, so no AV asks for a lane that does
not exist. Each training episode is one rollout (all AVs, all control steps), followed by a few
epochs of clipped-PPO minibatch updates; episodes end by the time limit, so the last value
bootstraps. Training episodes are recorded as phase `train`, then one greedy evaluation episode
as phase `eval` (with its baseline twin), all in run `--run` with the policy named `ppo_example`
in the run's profile snapshot. Then, e.g.:

    python examples/ppo_ring.py --profile smoke --scenario d25_av50 --episodes 3 --lake data/lake
    python -m lake catalog --lake data/lake
    python -m lake sql --lake data/lake "select * from pareto() where run = 'ppo_smoke'"
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.distributions import Categorical

from collect.env import RingEnv
from collect.profile import load_profile

POLICY = "ppo_example"


class Agent(nn.Module):
    """Actor and critic, one hidden layer each (CleanRL's `ppo.py` shape)."""

    def __init__(self, obs_size: int, hidden: int = 64) -> None:
        super().__init__()
        self.critic = nn.Sequential(nn.Linear(obs_size, hidden), nn.Tanh(), nn.Linear(hidden, 1))
        self.actor = nn.Sequential(nn.Linear(obs_size, hidden), nn.Tanh(), nn.Linear(hidden, 3))

    def value(self, x: torch.Tensor) -> torch.Tensor:
        return self.critic(x).squeeze(-1)

    def policy(self, x: torch.Tensor, mask: torch.Tensor) -> Categorical:
        return Categorical(logits=self.actor(x).masked_fill(~mask, -1e9))


def stack(obs: dict, infos: dict, agents: list[str]) -> tuple[torch.Tensor, torch.Tensor]:
    """The agents' observations [m, state_size] and possible actions [m, 3] as tensors."""
    x = torch.from_numpy(np.stack([obs[a] for a in agents]))
    mask = torch.from_numpy(np.stack([infos[a]["action_mask"] for a in agents]).astype(bool))
    return x, mask


def rollout(env: RingEnv, agent: Agent, greedy: bool = False) -> dict[str, torch.Tensor]:
    """One whole episode: per control step and AV the state, mask, action, log-prob, value and
    reward; `next_value` of the final state (the time limit truncates: it bootstraps)."""
    obs, infos = env.reset()
    names = env.possible_agents
    keys = ("x", "mask", "action", "logp", "value", "reward")
    out: dict[str, list[torch.Tensor]] = {k: [] for k in keys}
    while env.agents:
        x, mask = stack(obs, infos, names)
        with torch.no_grad():
            dist = agent.policy(x, mask)
            action = dist.probs.argmax(1) if greedy else dist.sample()
            value = agent.value(x)
        obs, rewards, _, _, infos = env.step({a: int(action[k]) for k, a in enumerate(names)})
        out["x"].append(x)
        out["mask"].append(mask)
        out["action"].append(action)
        out["logp"].append(dist.log_prob(action))
        out["value"].append(value)
        out["reward"].append(torch.tensor([rewards[a] for a in names], dtype=torch.float32))
    batch = {k: torch.stack(v) for k, v in out.items()}  # [T, m, ...]
    with torch.no_grad():
        batch["next_value"] = agent.value(stack(obs, infos, names)[0])
    return batch


def advantages(batch: dict[str, torch.Tensor], gamma: float, lam: float) -> torch.Tensor:
    """Generalised advantage estimates [T, m]; no terminal state, the last step bootstraps."""
    reward, value = batch["reward"], batch["value"]
    adv = torch.zeros_like(reward)
    last = torch.zeros_like(reward[0])
    for t in reversed(range(len(reward))):
        nxt = batch["next_value"] if t == len(reward) - 1 else value[t + 1]
        delta = reward[t] + gamma * nxt - value[t]
        adv[t] = last = delta + gamma * lam * last
    return adv


def ppo_update(agent: Agent, optimizer: torch.optim.Optimizer, batch: dict, args: Any) -> float:
    """A few epochs of clipped-PPO minibatch steps over one rollout; the last minibatch's loss."""
    adv = advantages(batch, args.gamma, args.gae_lambda)
    returns = (adv + batch["value"]).flatten()
    x, mask = batch["x"].flatten(0, 1), batch["mask"].flatten(0, 1)
    action, logp_old, adv = batch["action"].flatten(), batch["logp"].flatten(), adv.flatten()
    n = len(action)
    loss = torch.zeros(())
    for _ in range(args.update_epochs):
        for idx in torch.randperm(n).chunk(args.minibatches):
            dist = agent.policy(x[idx], mask[idx])
            ratio = (dist.log_prob(action[idx]) - logp_old[idx]).exp()
            a = (adv[idx] - adv[idx].mean()) / (adv[idx].std() + 1e-8)
            pg = torch.max(-a * ratio, -a * ratio.clamp(1 - args.clip, 1 + args.clip)).mean()
            v_loss = 0.5 * (agent.value(x[idx]) - returns[idx]).square().mean()
            loss = pg + args.vf_coef * v_loss - args.ent_coef * dist.entropy().mean()
            optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(agent.parameters(), 0.5)
            optimizer.step()
    return float(loss.detach())


def parser() -> argparse.ArgumentParser:
    """The argument parser of this example (`main` runs what it parses)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profile", default="smoke")
    parser.add_argument("--scenario", default="d25_av50")
    parser.add_argument("--episodes", type=int, default=3, help="training episodes")
    parser.add_argument("--lake", type=Path, default=Path("data/lake"))
    parser.add_argument("--run", default="ppo_smoke")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--lr", type=float, default=2.5e-4)
    parser.add_argument("--gamma", type=float, default=0.99)
    parser.add_argument("--gae-lambda", type=float, default=0.95)
    parser.add_argument("--update-epochs", type=int, default=4)
    parser.add_argument("--minibatches", type=int, default=4)
    parser.add_argument("--clip", type=float, default=0.2)
    parser.add_argument("--vf-coef", type=float, default=0.5)
    parser.add_argument("--ent-coef", type=float, default=0.01)
    return parser


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = parser().parse_args(argv)

    profile = load_profile(args.profile)
    torch.manual_seed(args.seed)
    torch.set_num_threads(profile.dqn.torch_threads)  # as the built-in DQN: small nets, 2 cores
    record = {"lake": args.lake, "run": args.run, "policy": POLICY}
    train_env = RingEnv(profile, args.scenario, "train", **record)
    agent = Agent(profile.control.state_size)
    optimizer = torch.optim.Adam(agent.parameters(), lr=args.lr, eps=1e-5)
    t0 = time.perf_counter()
    train_rewards, losses = [], []
    for _ in range(args.episodes):
        batch = rollout(train_env, agent)
        train_rewards.append(float(batch["reward"].mean()))
        losses.append(ppo_update(agent, optimizer, batch, args))
        print(
            f"train episode {train_env.episode}: mean reward per AV-step "
            f"{train_rewards[-1]:.4f}, loss {losses[-1]:.4f}"
        )
    eval_env = RingEnv(profile, args.scenario, "eval", **record)  # with its baseline twin
    evaluation = rollout(eval_env, agent, greedy=True)
    result = {
        "train_mean_reward": train_rewards,
        "loss": losses,
        "eval_mean_reward": float(evaluation["reward"].mean()),
        "eval_episode": eval_env.episode,
        "wall_s": time.perf_counter() - t0,
    }
    print(
        f"eval episode {eval_env.episode}: mean reward per AV-step "
        f"{result['eval_mean_reward']:.4f}; {result['wall_s']:.1f} s wall; run {args.run!r} "
        f"in {args.lake}"
    )
    return result


if __name__ == "__main__":
    main()
