"""Versioned entry point of the flock environment (PettingZoo ``<name>_vN`` convention).

``from flockenv import flock_v0``; ``flock_v0.parallel_env(**kwargs)``,
``flock_v0.env(**kwargs)`` (AEC, order enforcing) and ``flock_v0.raw_env(**kwargs)``.
The version is bumped whenever dynamics, observations or rewards change (see the
Version History in :mod:`flockenv.env.flock`).
"""

from flockenv.env.flock import FlockParallelEnv, env, parallel_env, raw_env

__all__ = ["FlockParallelEnv", "env", "parallel_env", "raw_env"]
