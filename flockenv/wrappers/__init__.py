"""Adapters from the flock environment to training libraries.

Public names: :class:`~flockenv.wrappers.sb3.FlockVecEnv`, a native Stable-Baselines3
``VecEnv`` in which every bird of one or more flocks is one slot (parameter sharing), and
:class:`~flockenv.wrappers.sb3.ScaledActions` (policy actions in units of a force scale).
This package depends on :mod:`flockenv.env`, never the other way round; importing it
needs ``stable-baselines3`` (the ``train`` extra).
"""

from flockenv.wrappers.sb3 import FlockVecEnv, ScaledActions

__all__ = ["FlockVecEnv", "ScaledActions"]
