"""The multi-agent flock environment (PettingZoo) and its Gymnasium view.

Public names: :class:`FlockParallelEnv` with the factories :func:`parallel_env`,
:func:`raw_env`, :func:`env`; :class:`FlockEnvConfig`; :class:`ObservationLayout`;
:class:`FlockGymEnv` and :func:`register_envs` (``flockenv/Flock-v0``); the GIF helpers
:func:`write_gif` and :func:`record_episode`.
"""

from flockenv.env.config import FlockEnvConfig
from flockenv.env.flock import FlockParallelEnv, env, parallel_env, raw_env
from flockenv.env.gym_env import ENV_ID, FlockGymEnv, register_envs
from flockenv.env.render import record_episode, write_gif
from flockenv.env.spaces import ObservationLayout

__all__ = [
    "ENV_ID",
    "FlockEnvConfig",
    "FlockGymEnv",
    "FlockParallelEnv",
    "ObservationLayout",
    "env",
    "parallel_env",
    "raw_env",
    "record_episode",
    "register_envs",
    "write_gif",
]
