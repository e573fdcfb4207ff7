"""The ring as PettingZoo users expect an environment module (as `pettingzoo.butterfly.
pistonball_v6`): `parallel_env(...)` is `collect.env.RingEnv` (every AV an agent),
`env(...)` its AEC form, `raw_env` the same. The arguments are `RingEnv`'s:

    from ringlake import ring_v0
    env = ring_v0.parallel_env(profile="smoke", scenario="d25_av50")
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils.conversions import parallel_to_aec

from collect.env import RingEnv


def parallel_env(**kwargs: Any) -> RingEnv:
    """The parallel environment: `RingEnv(**kwargs)` (profile, scenario, phase, recording)."""
    return RingEnv(**kwargs)


def env(**kwargs: Any) -> Any:
    """The AEC form of `parallel_env(**kwargs)` (PettingZoo's `parallel_to_aec`)."""
    return parallel_to_aec(parallel_env(**kwargs))


raw_env = env
