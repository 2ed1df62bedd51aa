r"""The one episode loop of the project, with pluggable accumulators.

Every number that the project reports about "an episode of a controller" -- the law
search's objective, the baseline evaluation's table, the analysis's evaluation at
unseen sizes and its typical observations, the SB3 adapter's episode summaries --
is computed here, so the callers cannot drift apart.

:func:`run_episode` drives a :class:`~flockenv.env.flock.FlockParallelEnv` through
its array path from ``reset_array(seed, options)`` to truncation (``max_cycles`` env
steps) or termination (an unstable integration), calling each accumulator on the
reset and after every step, and returns the merged records of the accumulators.
Callers that step the env themselves (the SB3 ``VecEnv`` steps many flocks in lock
step) drive the same accumulators with :meth:`Accumulator.reset` /
:meth:`Accumulator.step` / :meth:`Accumulator.result`.

Accumulators (compose any number; :class:`EpisodeMeans` is always included by
:func:`run_episode`):

============================  ==============================================================
:class:`EpisodeMeans`         ``reward`` (mean over steps and birds), ``return`` (sum over
                              steps of the mean over birds), episode means of
                              ``team_reward, corr_term, drift_term, drift_penalty,
                              s_over_v0, polarization``; ``s_std`` (std of ``s_t / v0``
                              over steps); ``xi_over_L`` and ``n_xi``; ``steps``,
                              ``terminated``, ``truncated``, ``N``, ``L``
:class:`HalfMeans`            first/second-half means of ``s / v0`` and ``xi / L`` (a
                              stationarity check)
:class:`SpeedHistogram`       histogram of the single-bird ``|v_i| / v0_i`` every
                              ``every`` steps (bins :data:`SPEED_BINS`)
:class:`ObservationQuantiles` per-column quantiles of the observations after a burn-in
============================  ==============================================================

``xi / L`` of an episode is the mean over the refreshes (steps with ``xi_age == 0``,
every ``corr_every`` steps) that happened during it. An interval with no refresh
scores the value *in force* -- the last refresh before it, or the value computed at
the reset -- because that is the ``xi`` the per-step reward used; it is never 0.

The records are plain Python numbers (and a numpy array for the histogram and the
quantiles); :func:`summarize_by` groups records (e.g. per flock size) into means.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np

#: Bin edges of the single-bird speed histogram (units of v0_i).
SPEED_BINS = np.linspace(0.0, 2.0, 201)

#: Per-step team info keys averaged over the episode by :class:`EpisodeMeans`.
STEP_MEAN_KEYS = (
    "team_reward",
    "corr_term",
    "drift_term",
    "drift_penalty",
    "s_over_v0",
    "polarization",
)


class Accumulator:
    """Collects one statistic of an episode.

    Subclasses implement the three hooks; :func:`run_episode` calls ``reset`` once
    after ``env.reset_array``, ``step`` after every ``env.step_array`` (``k`` counts
    from 0) and ``result`` at the end.
    """

    def reset(self, env: Any, obs: np.ndarray, info: Mapping[str, Any]) -> None:
        """Start an episode (``obs``, ``info``: the reset's)."""

    def step(self, k: int, obs: np.ndarray, reward: np.ndarray, info: Mapping[str, Any]) -> None:
        """Record env step ``k`` (0-based) and its outcome."""

    def result(self) -> dict[str, Any]:
        """The episode's record (merged into :func:`run_episode`'s output)."""
        return {}


class _XiTracker:
    """Mean of the ``xi / L`` refreshes, falling back to the value in force."""

    def __init__(self, in_force: float) -> None:
        self.values: list[float] = []
        self.in_force = float(in_force)

    def add(self, info: Mapping[str, Any]) -> None:
        if info["xi_age"] == 0:  # xi was refreshed on this step
            self.values.append(info["xi_over_L"])
        self.in_force = float(info["xi_over_L"])

    def mean(self, fallback: float) -> float:
        return float(np.mean(self.values)) if self.values else float(fallback)


class EpisodeMeans(Accumulator):
    """Episode means of the per-step reward and team info (module docstring)."""

    def reset(self, env: Any, obs: np.ndarray, info: Mapping[str, Any]) -> None:  # noqa: D102
        self.n = int(env.n_birds)
        self.length = float(env.length)  # the longest box side: L of xi / L
        self.sums = dict.fromkeys(STEP_MEAN_KEYS, 0.0)
        self.reward_sum = 0.0
        self.s_sq = 0.0
        self.steps = 0
        self.terminated = False
        self.truncated = False
        self.xi_reset = float(info["xi_over_L"])
        self.xi = _XiTracker(self.xi_reset)

    def step(self, k: int, obs: np.ndarray, reward: np.ndarray, info: Mapping[str, Any]) -> None:  # noqa: D102
        self.steps += 1
        self.reward_sum += float(reward.mean())
        for key in STEP_MEAN_KEYS:
            self.sums[key] += info[key]
        s = info["s_over_v0"]
        self.s_sq += s * s
        self.xi.add(info)

    def end(self, terminated: bool, truncated: bool) -> None:
        """Record how the episode ended (called by :func:`run_episode`)."""
        self.terminated = bool(terminated)
        self.truncated = bool(truncated)

    def result(self) -> dict[str, Any]:  # noqa: D102
        steps = max(1, self.steps)
        mean = {k: v / steps for k, v in self.sums.items()}
        return {
            "reward": self.reward_sum / steps,
            "return": self.reward_sum,
            **mean,
            "s_std": math.sqrt(max(0.0, self.s_sq / steps - mean["s_over_v0"] ** 2)),
            "xi_over_L": self.xi.mean(self.xi_reset),
            "n_xi": len(self.xi.values),
            "steps": self.steps,
            "terminated": self.terminated,
            "truncated": self.truncated,
            "N": self.n,
            "L": self.length,
        }


class HalfMeans(Accumulator):
    """First- and second-half means of ``s / v0`` and ``xi / L`` of a ``steps``-step episode.

    Step ``k`` belongs to the second half when ``k >= steps // 2``. A half with no
    ``xi`` refresh scores the value in force at its end (module docstring).
    """

    def __init__(self, steps: int) -> None:
        self.half = int(steps) // 2

    def reset(self, env: Any, obs: np.ndarray, info: Mapping[str, Any]) -> None:  # noqa: D102
        self.s = [0.0, 0.0]
        self.n = [0, 0]
        self.xi = [_XiTracker(info["xi_over_L"]), None]

    def step(self, k: int, obs: np.ndarray, reward: np.ndarray, info: Mapping[str, Any]) -> None:  # noqa: D102
        h = int(k >= self.half)
        if h and self.xi[1] is None:
            self.xi[1] = _XiTracker(self.xi[0].in_force)
        self.s[h] += info["s_over_v0"]
        self.n[h] += 1
        self.xi[h].add(info)

    def result(self) -> dict[str, Any]:  # noqa: D102
        first = self.xi[0]
        second = self.xi[1] if self.xi[1] is not None else _XiTracker(first.in_force)
        return {
            "s_first_half": self.s[0] / max(1, self.n[0]),
            "s_second_half": self.s[1] / max(1, self.n[1]),
            "xi_first_half": first.mean(first.in_force),
            "xi_second_half": second.mean(second.in_force),
        }


class SpeedHistogram(Accumulator):
    """Histogram ``speed_hist`` of the single-bird ``|v_i| / v0_i`` (observation column 0).

    Args:
        every: record after every ``every``-th env step (steps ``every - 1``,
            ``2 every - 1``, ...).
        bins: bin edges (default :data:`SPEED_BINS`).
    """

    def __init__(self, every: int, bins: np.ndarray = SPEED_BINS) -> None:
        if int(every) < 1:
            raise ValueError(f"SpeedHistogram: every={every!r} must be >= 1")
        self.every = int(every)
        self.bins = bins

    def reset(self, env: Any, obs: np.ndarray, info: Mapping[str, Any]) -> None:  # noqa: D102
        self.hist = np.zeros(len(self.bins) - 1, dtype=np.int64)

    def step(self, k: int, obs: np.ndarray, reward: np.ndarray, info: Mapping[str, Any]) -> None:  # noqa: D102
        if (k + 1) % self.every == 0:
            u = obs[:, 0].astype(np.float64)  # column 0: |v_i| / v0_i
            self.hist += np.histogram(u, bins=self.bins)[0]

    def result(self) -> dict[str, Any]:  # noqa: D102
        return {"speed_hist": self.hist}


class ObservationQuantiles(Accumulator):
    """Per-column quantiles ``obs_quantiles`` (``(len(q), k)``) of observations after a burn-in.

    Args:
        burn_in: the observations returned by steps ``k >= burn_in`` are recorded.
        quantiles: the quantile levels.
    """

    def __init__(self, burn_in: int, quantiles: Sequence[float] = (0.05, 0.5, 0.95)) -> None:
        self.burn_in = int(burn_in)
        self.quantiles = tuple(float(q) for q in quantiles)

    def reset(self, env: Any, obs: np.ndarray, info: Mapping[str, Any]) -> None:  # noqa: D102
        self.rows: list[np.ndarray] = []

    def step(self, k: int, obs: np.ndarray, reward: np.ndarray, info: Mapping[str, Any]) -> None:  # noqa: D102
        if k >= self.burn_in:
            self.rows.append(np.asarray(obs, dtype=np.float64))

    def result(self) -> dict[str, Any]:  # noqa: D102
        if not self.rows:
            return {"obs_quantiles": None, "obs_rows": 0}
        data = np.concatenate(self.rows)
        return {"obs_quantiles": np.quantile(data, self.quantiles, axis=0), "obs_rows": len(data)}


def run_episode(
    policy: Callable[[np.ndarray], np.ndarray],
    env: Any,
    seed: int | None = None,
    options: dict | None = None,
    accumulators: Iterable[Accumulator] = (),
) -> dict[str, Any]:
    """One episode of ``policy`` on a :class:`~flockenv.env.flock.FlockParallelEnv`.

    Args:
        policy: observations ``(N, k)`` -> forces ``(N, 1)`` or ``(N,)``.
        env: the env (its ``max_cycles`` sets the episode length).
        seed: reset seed (physics noise and snapshot choice).
        options: reset options (``{"snapshot_index": k}``, ``{"state": ...}``).
        accumulators: extra statistics (module docstring); :class:`EpisodeMeans` is
            always computed.

    Returns:
        The merged records of :class:`EpisodeMeans` and ``accumulators``; a terminated
        (unstable) episode is averaged over the steps it ran.
    """
    means = EpisodeMeans()
    accs: list[Accumulator] = [means, *accumulators]
    obs, info = env.reset_array(seed=seed, options=options)
    for acc in accs:
        acc.reset(env, obs, info)
    k = 0
    while True:
        obs, rew, term, trunc, info = env.step_array(policy(obs))
        for acc in accs:
            acc.step(k, obs, rew, info)
        k += 1
        if term or trunc:
            means.end(term, trunc)
            break
    out: dict[str, Any] = {}
    for acc in accs:
        out.update(acc.result())
    return out


def summarize_by(
    records: Iterable[Mapping[str, Any]], by: str | Sequence[str], keys: Sequence[str]
) -> list[dict[str, Any]]:
    """Group episode records by ``by`` and average ``keys`` (plus ``episodes``: the count).

    Groups keep the order of their first record. Non-finite values are averaged too
    (a NaN in a group gives a NaN mean).
    """
    by = (by,) if isinstance(by, str) else tuple(by)
    groups: dict[tuple, list[Mapping[str, Any]]] = {}
    for r in records:
        groups.setdefault(tuple(r[b] for b in by), []).append(r)
    out = []
    for key, rs in groups.items():
        row: dict[str, Any] = dict(zip(by, key, strict=True))
        row["episodes"] = len(rs)
        for k in keys:
            row[k] = float(np.mean([float(r[k]) for r in rs]))
        out.append(row)
    return out


__all__ = [
    "SPEED_BINS",
    "STEP_MEAN_KEYS",
    "Accumulator",
    "EpisodeMeans",
    "HalfMeans",
    "ObservationQuantiles",
    "SpeedHistogram",
    "run_episode",
    "summarize_by",
]
