"""Versioned entry point of the ``flock_v2`` task: ``flock_v1`` with its protocol as defaults.

``from flockenv import flock_v2``; ``flock_v2.parallel_env(**kwargs)``,
``flock_v2.env(**kwargs)`` (AEC, order enforcing), ``flock_v2.raw_env(**kwargs)`` and
``gymnasium.make("flockenv/Flock-v2")``.

The physics, observations, reward and weights are ``flock_v1``'s
(:data:`flockenv.env.config.FLOCK_V1_DEFAULTS`: ``tau = T / v0^2 = 0.05``, box
``64 x 4 x 4``, ``a_max = 0.5``, ``r = xi / xi_ref - 2.5 |s_avg / v0 - 1|``). What v2 adds
is the protocol the task is evaluated and trained under, as the defaults
(:data:`flockenv.env.config.FLOCK_V2_DEFAULTS`), so that ``flock_v2.parallel_env()`` with
no arguments is the task:

* one decision every 0.1 time units (``substeps = 10``; ``xi`` every time unit,
  ``corr_every = 10``; all-pairs ``C(r)``);
* every episode starts from a thermalised flock (``warm_start = "marginal"``,
  ``lam = 0.01``, 200 time units; cached on disk), not from the lattice;
* ``max_cycles`` follows the flock, ``clip(round(2.05e6 / N), 2000, 20000)`` env steps
  (:data:`flockenv.env.config.FLOCK_V2_EPISODE`): 2000 time units at N = 27, 200.2 at
  N = 1024, unless ``max_cycles`` is given.

The evaluation reads the same constants (:data:`flockenv.env.config.TASK_PROTOCOLS`;
``configs/eval/flock_v2.yaml``, ``baselines.score``). ``flock_v1`` is unchanged: the
defaults of an existing version are never edited (a change that alters what an existing
call returns is a new version). Every argument can still be passed and overrides its v2
default.

Example:
    >>> from flockenv import flock_v2
    >>> cfg = flock_v2.config(L=3)
    >>> cfg.N, cfg.substeps, cfg.max_cycles, cfg.warm_start
    (27, 10, 20000, 'marginal')
    >>> flock_v2.config().max_cycles, flock_v2.config().L
    (2002, 64)
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils import parallel_to_aec, wrappers

from flockenv.env.config import FLOCK_V2_DEFAULTS, FlockEnvConfig, with_task
from flockenv.env.flock import FlockParallelEnv

__all__ = ["DEFAULTS", "FlockV2ParallelEnv", "config", "env", "parallel_env", "raw_env"]

#: The v2 defaults (a copy, for reading; ``max_cycles`` is the default box's).
DEFAULTS: dict[str, Any] = dict(FLOCK_V2_DEFAULTS)


def config(**kwargs: Any) -> FlockEnvConfig:
    """The validated v2 configuration, ``kwargs`` overriding its defaults.

    ``max_cycles`` follows the flock size unless given (module docstring).
    """
    return FlockEnvConfig.from_dict(with_task("flock_v2", kwargs))


class FlockV2ParallelEnv(FlockParallelEnv):
    """:class:`~flockenv.env.flock.FlockParallelEnv` named ``flock_v2``, v2 defaults.

    Args:
        config: a complete configuration (used as it is), or ``None`` for the v2 defaults.
        **kwargs: fields of :class:`~flockenv.env.config.FlockEnvConfig`; they override
            ``config`` or the v2 defaults.
    """

    metadata: dict[str, Any] = {**FlockParallelEnv.metadata, "name": "flock_v2"}

    def __init__(self, config: FlockEnvConfig | None = None, **kwargs: Any) -> None:
        if config is None:
            config = FlockEnvConfig.from_dict(with_task("flock_v2", kwargs))
            kwargs = {}
        super().__init__(config, **kwargs)


def parallel_env(**kwargs: Any) -> FlockV2ParallelEnv:
    """The parallel env of the v2 task."""
    return FlockV2ParallelEnv(**kwargs)


def raw_env(**kwargs: Any):
    """The AEC env of the v2 task without wrappers."""
    return parallel_to_aec(parallel_env(**kwargs))


def env(**kwargs: Any):
    """The AEC env of the v2 task with PettingZoo's order-enforcing wrapper."""
    return wrappers.OrderEnforcingWrapper(raw_env(**kwargs))
