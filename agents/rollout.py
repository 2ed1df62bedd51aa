r"""Whole-episode rollouts of a batch policy on the flock env (array path).

Shared by the law search (its objective), the analysis (evaluation on the
paper's axes) and the training callbacks: one definition of "the episode reward
of a controller".

:func:`run_episode` drives ``env`` with ``policy`` from ``reset_array(seed)`` to
truncation (``max_cycles`` env steps) or termination and returns the episode
means of the env's per-step team info (see :mod:`flockenv.env.flock`,
*Rewards*)::

    reward         mean over steps and birds of the per-step reward
    corr_term      mean of w_corr xi / L
    drift_term     mean of -w_drift ((s - v0) / v0)^2
    drift_penalty  mean of ((s - v0) / v0)^2
    s_over_v0      mean group speed s / v0;  s_std: its standard deviation over steps
    polarization   mean Phi
    xi_over_L      mean of xi / L over the refreshes (every corr_every steps); n_xi of them
    steps, terminated, N, L
    speed_hist     (optional) histogram counts of the single-bird |v_i| / v0_i
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

#: Bin edges of the single-bird speed histogram (units of v0_i).
SPEED_BINS = np.linspace(0.0, 2.0, 201)

_KEYS = ("corr_term", "drift_term", "drift_penalty", "s_over_v0", "polarization")


def run_episode(
    policy: Callable[[np.ndarray], np.ndarray],
    env: Any,
    seed: int | None = None,
    options: dict | None = None,
    speed_every: int = 0,
) -> dict[str, Any]:
    """One episode of ``policy`` on a :class:`~flockenv.env.flock.FlockParallelEnv`.

    Args:
        policy: observations ``(N, k)`` -> forces ``(N, 1)`` or ``(N,)``.
        env: the env (its ``max_cycles`` sets the episode length).
        seed: reset seed (physics noise and snapshot choice).
        options: reset options (``{"snapshot_index": k}``, ``{"state": ...}``).
        speed_every: if > 0, histogram the single-bird speeds ``|v_i| / v0_i``
            every ``speed_every`` env steps (bins :data:`SPEED_BINS`).

    Returns:
        The episode record (module docstring); a terminated (unstable) episode is
        averaged over the steps it ran.
    """
    obs, info = env.reset_array(seed=seed, options=options)
    sums = dict.fromkeys(_KEYS, 0.0)
    s_sq = 0.0
    reward_sum = 0.0
    xi: list[float] = []
    hist = np.zeros(len(SPEED_BINS) - 1, dtype=np.int64) if speed_every > 0 else None
    steps = 0
    terminated = False
    while True:
        obs, rew, term, trunc, info = env.step_array(policy(obs))
        steps += 1
        reward_sum += float(rew.mean())
        for key in _KEYS:
            sums[key] += info[key]
        s_sq += info["s_over_v0"] ** 2
        if info["xi_age"] == 0:
            xi.append(info["xi_over_L"])
        if hist is not None and steps % speed_every == 0:
            u = obs[:, 0].astype(np.float64)  # column 0: |v_i| / v0_i
            hist += np.histogram(u, bins=SPEED_BINS)[0]
        if term or trunc:
            terminated = bool(term)
            break
    mean = {k: v / steps for k, v in sums.items()}
    out: dict[str, Any] = {
        "reward": reward_sum / steps,
        **mean,
        "s_std": math.sqrt(max(0.0, s_sq / steps - mean["s_over_v0"] ** 2)),
        "xi_over_L": float(np.mean(xi)) if xi else 0.0,
        "n_xi": len(xi),
        "steps": steps,
        "terminated": terminated,
        "N": int(env.n_birds),
        "L": float(max(env.box)),
    }
    if hist is not None:
        out["speed_hist"] = hist
    return out
