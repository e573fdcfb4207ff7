"""The ring as PettingZoo users expect an environment module (as `pettingzoo.butterfly.
pistonball_v6`): `parallel_env(...)` is `collect.env.RingEnv` (every AV an agent),
`env(...)` its AEC form, `raw_env` the same; `gym_env(...)` is `collect.env.RingGymEnv`, what
the `ringlake/Ring-v0` id makes. The arguments are `RingEnv`'s; recording into a lake, each
evaluation episode also gets its `keep`, `random` and `seek` twins, played by the built-in loop
(`collect.train.record_comparator_twins`; `twins=None` records none):

    from ringlake import ring_v0
    env = ring_v0.parallel_env(profile="smoke", scenario="d25_av50")
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils.conversions import parallel_to_aec

from collect.env import RingEnv, RingGymEnv
from collect.train import record_comparator_twins


def parallel_env(**kwargs: Any) -> RingEnv:
    """The parallel environment: `RingEnv(**kwargs)` (profile, scenario, phase, recording)."""
    kwargs.setdefault("twins", record_comparator_twins)
    return RingEnv(**kwargs)


def gym_env(*args: Any, **kwargs: Any) -> RingGymEnv:
    """The single-agent environment of the `ringlake/Ring-v0` id: `RingGymEnv(...)`."""
    kwargs.setdefault("twins", record_comparator_twins)
    return RingGymEnv(*args, **kwargs)


def env(**kwargs: Any) -> Any:
    """The AEC form of `parallel_env(**kwargs)` (PettingZoo's `parallel_to_aec`)."""
    return parallel_to_aec(parallel_env(**kwargs))


raw_env = env
