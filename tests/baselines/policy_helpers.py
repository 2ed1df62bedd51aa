"""Policies for the tests of ``--policy module:callable`` (``tests.baselines.policy_helpers``).

Module-level, so that worker processes can import them by name.
"""

from __future__ import annotations

import numpy as np

from baselines.controllers import LinearController

#: The stiffness of :func:`linear` (the tests' built-in twin is ``linear g=1``).
G = 1.0
#: Observation batch sizes seen by :func:`counting_linear`'s policies, in call order.
CALLS: list[int] = []
#: Not callable: a spec naming it is refused.
NOT_CALLABLE = 3


def linear(env):
    """Factory: the linear law ``f = 2 G (v0_i - |v_i|)`` for ``env``'s ``v0``."""
    return LinearController(g=G, v0=env.config.v0)


def linear_v1(obs: np.ndarray) -> np.ndarray:
    """The linear law ``g = 1`` as a plain function for ``v0 = 1`` (no factory)."""
    return 2.0 * G * (obs[:, 1] - obs[:, 0] * obs[:, 1])[:, None]


def counting_linear(env):
    """Factory: :func:`linear`, recording the size of every batch it is called on."""
    law = linear(env)

    def policy(obs: np.ndarray) -> np.ndarray:
        CALLS.append(len(obs))
        return law(obs)

    return policy


def wrong_shape(obs: np.ndarray) -> np.ndarray:
    """Two forces per bird: refused."""
    return np.zeros((len(obs), 2))


def nan_force(obs: np.ndarray) -> np.ndarray:
    """A NaN force for bird 3: refused."""
    out = np.zeros((len(obs), 1))
    out[3] = np.nan
    return out


def returns_none(env):
    """A factory that returns no policy: refused."""
    return None
