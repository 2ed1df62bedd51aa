"""Versioned entry point of the ``flock_v1`` task (PettingZoo ``<name>_vN`` convention).

``from flockenv import flock_v1``; ``flock_v1.parallel_env(**kwargs)``,
``flock_v1.env(**kwargs)`` (AEC, order enforcing) and ``flock_v1.raw_env(**kwargs)``.
The environment of :mod:`flockenv.flock_v0` with the defaults of
:data:`flockenv.env.config.FLOCK_V1_DEFAULTS` (the regime where linear and marginal
control separate; see the Version History in :mod:`flockenv.env.flock`). Every argument
can still be passed and overrides its v1 default.

Its defaults are not the protocol the task is evaluated and trained under (one physics
step per decision, a lattice start, one ``max_cycles`` for every size): that is
:mod:`flockenv.flock_v2`, the same task with the protocol as its defaults. ``flock_v1``
keeps its defaults so that existing calls return what they did.
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils import parallel_to_aec, wrappers

from flockenv.env.config import FLOCK_V1_DEFAULTS, FlockEnvConfig, with_task
from flockenv.env.flock import FlockParallelEnv

__all__ = ["DEFAULTS", "FlockV1ParallelEnv", "config", "env", "parallel_env", "raw_env"]

#: The v1 defaults (a copy, for reading).
DEFAULTS: dict[str, Any] = dict(FLOCK_V1_DEFAULTS)


def config(**kwargs: Any) -> FlockEnvConfig:
    """The validated v1 configuration, ``kwargs`` overriding its defaults."""
    return FlockEnvConfig.from_dict(with_task("flock_v1", kwargs))


class FlockV1ParallelEnv(FlockParallelEnv):
    """:class:`~flockenv.env.flock.FlockParallelEnv` named ``flock_v1``, v1 defaults.

    Args:
        config: a complete configuration (used as it is), or ``None`` for the v1 defaults.
        **kwargs: fields of :class:`~flockenv.env.config.FlockEnvConfig`; they override
            ``config`` or the v1 defaults.
    """

    metadata: dict[str, Any] = {**FlockParallelEnv.metadata, "name": "flock_v1"}

    def __init__(self, config: FlockEnvConfig | None = None, **kwargs: Any) -> None:
        if config is None:
            config = FlockEnvConfig.from_dict(with_task("flock_v1", kwargs))
            kwargs = {}
        super().__init__(config, **kwargs)


def parallel_env(**kwargs: Any) -> FlockV1ParallelEnv:
    """The parallel env of the v1 task."""
    return FlockV1ParallelEnv(**kwargs)


def raw_env(**kwargs: Any):
    """The AEC env of the v1 task without wrappers."""
    return parallel_to_aec(parallel_env(**kwargs))


def env(**kwargs: Any):
    """The AEC env of the v1 task with PettingZoo's order-enforcing wrapper."""
    return wrappers.OrderEnforcingWrapper(raw_env(**kwargs))
