"""ringlake's one command line: the composition of the four packages (collect, then the lake's
catalog, then the relations of `queries`) happens here and nowhere else.

Importing ringlake also registers its environments with Gymnasium (docs/agents.md):
`gymnasium.make("ringlake/Ring-v0", scenario=..., profile=...)` is `collect.env.RingGymEnv`
(through `ringlake.ring_v0.gym_env`)
(one AV learns, the others scripted); `ringlake.ring_v0` is the PettingZoo module of the
multi-agent `RingEnv` (`ring_v0.parallel_env(...)`, `ring_v0.env(...)`).
"""

from gymnasium.envs.registration import register, registry

ENV_ID = "ringlake/Ring-v0"

if ENV_ID not in registry:
    # no max_episode_steps: the environment truncates itself at the phase's episode length
    register(id=ENV_ID, entry_point="ringlake.ring_v0:gym_env")
