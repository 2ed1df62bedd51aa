"""Gymnasium view of the flock: one centralised agent controls every bird.

``gymnasium.make("flockenv/Flock-v0", **kwargs)`` (after :func:`register_envs`)
returns a :class:`FlockGymEnv` over ``flock_v0``; ``"flockenv/Flock-v1"`` and
``"flockenv/Flock-v2"`` over the ``flock_v1`` and ``flock_v2`` tasks (their defaults under
``kwargs``, :data:`ENV_IDS`). Observation ``(N, k)`` (every bird's observation,
see :mod:`flockenv.env.flock`; ``flatten=True`` gives ``(N * k,)``), action ``(N,)``
and reward the mean of the birds' rewards (equal to the shared team reward when
``w_ind = 0``). Episode end, rendering and ``info`` are those of the parallel env.

Actions are normalised by default: ``a in [-1, 1]^N`` means the speed force
``a_max * a`` (the convention SB3 and most continuous-control code expect);
``normalize_actions=False`` gives the physical ``[-a_max, a_max]`` force.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from flockenv.env.config import FlockEnvConfig, with_task
from flockenv.env.flock import FlockParallelEnv
from flockenv.env.inputs import check_seed

ENV_ID = "flockenv/Flock-v0"
#: Gymnasium id -> the named task (:data:`flockenv.env.config.TASKS`) whose defaults it has.
ENV_IDS: dict[str, str] = {
    ENV_ID: "flock_v0",
    "flockenv/Flock-v1": "flock_v1",
    "flockenv/Flock-v2": "flock_v2",
}


class FlockGymEnv(gym.Env):
    """Centralised single-agent Gymnasium env over one flock.

    Args:
        flatten: flatten observations to ``(N * k,)``.
        normalize_actions: actions in ``[-1, 1]`` scaled by ``a_max``.
        config: optional :class:`~flockenv.env.config.FlockEnvConfig` (used as it is,
            ``kwargs`` on top; ``task`` is then ignored).
        task: the named task whose defaults ``kwargs`` override (``"flock_v0"``: none;
            ``"flock_v1"``, ``"flock_v2"``; :func:`flockenv.env.config.with_task`).
        **kwargs: fields of :class:`~flockenv.env.config.FlockEnvConfig`.
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 15}

    def __init__(
        self,
        flatten: bool = False,
        normalize_actions: bool = True,
        config: FlockEnvConfig | None = None,
        task: str = "flock_v0",
        **kwargs: Any,
    ) -> None:
        if config is None and task != "flock_v0":
            config, kwargs = FlockEnvConfig.from_dict(with_task(task, kwargs)), {}
        self.par_env = FlockParallelEnv(config, **kwargs)
        self.task = task
        self.render_mode = self.par_env.render_mode
        self.flatten = bool(flatten)
        self.normalize_actions = bool(normalize_actions)
        n, a_max = self.par_env.n_birds, self.par_env.config.a_max
        box = self.par_env.layout.flock_space(n)
        if self.flatten:
            box = spaces.Box(box.low.reshape(-1), box.high.reshape(-1), (box.low.size,), box.dtype)
        self.observation_space = box
        bound = 1.0 if self.normalize_actions else a_max
        self.action_space = spaces.Box(np.float32(-bound), np.float32(bound), (n,), np.float32)
        self._scale = a_max if self.normalize_actions else 1.0

    def _obs(self, obs: np.ndarray) -> np.ndarray:
        return obs.reshape(-1) if self.flatten else obs

    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode (``seed`` seeds the physics, as in the parallel env)."""
        seed = check_seed(seed)
        super().reset(seed=seed)
        obs, info = self.par_env.reset_array(seed=seed, options=options)
        return self._obs(obs), dict(info)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply ``(N,)`` or ``(N, 1)`` actions (as ``step_array``); returns the mean reward."""
        n = self.par_env.n_birds
        a = np.asarray(action, dtype=np.float64) if action is not None else None
        if a is None or a.shape not in ((n,), (n, 1)):
            shape = None if a is None else a.shape
            raise ValueError(f"action: expected shape ({n},) or ({n}, 1), got {shape}")
        obs, rew, term, trunc, info = self.par_env.step_array(a * self._scale)
        return self._obs(obs), float(rew.mean()), bool(term), bool(trunc), dict(info)

    def render(self) -> np.ndarray | None:
        """See :meth:`FlockParallelEnv.render`."""
        return self.par_env.render()

    def close(self) -> None:
        """Close the viewer."""
        self.par_env.close()


def register_envs() -> None:
    """Register ``flockenv/Flock-v0``, ``-v1`` and ``-v2`` with Gymnasium (idempotent).

    Importing :mod:`flockenv.env` already calls it, so both
    ``import flockenv.env; gymnasium.make("flockenv/Flock-v2")`` and
    ``gymnasium.make("flockenv.env:flockenv/Flock-v2")`` work. Each id is a
    :class:`FlockGymEnv` with the defaults of its task (:data:`ENV_IDS`); ``make``'s
    keyword arguments override them. Gymnasium reads the ids as versions of one env, so
    ``make("flockenv/Flock-v0")`` and ``-v1`` log its "out of date, consider v2"
    ``DeprecationWarning``; both stay supported, unchanged.
    """
    for env_id, task in ENV_IDS.items():
        if env_id not in gym.registry:
            kwargs = {} if task == "flock_v0" else {"task": task}
            gym.register(id=env_id, entry_point="flockenv.env.gym_env:FlockGymEnv", kwargs=kwargs)


register_envs()
