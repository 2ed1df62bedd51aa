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

=============================  ==============================================================
:class:`EpisodeMeans`          ``reward`` (mean over steps and birds), ``return`` (sum over
                               steps of the mean over birds), episode means of
                               ``team_reward, corr_term, drift_term, drift_penalty,
                               s_over_v0, polarization``; ``s_std`` (std of ``s_t / v0``
                               over steps); ``xi_over_L`` and ``n_xi``; ``steps``,
                               ``terminated``, ``truncated``, ``N``, ``L``
:class:`HalfMeans`             first/second-half means of ``s / v0`` and ``xi / L`` (a
                               stationarity check)
:class:`SpeedHistogram`        histogram of the single-bird ``|v_i| / v0_i`` every
                               ``every`` steps (bins :data:`SPEED_BINS`)
:class:`ObservationQuantiles`  per-column quantiles of the observations after a burn-in
=============================  ==============================================================

``xi / L`` of an episode is the mean over the refreshes (steps with ``xi_age == 0``,
every ``corr_every`` steps) that happened during it. An interval with no refresh
scores the value *in force* -- the last refresh before it, or the value computed at
the reset -- because that is the ``xi`` the per-step reward used; it is never 0.

The records are plain Python numbers (and a numpy array for the histogram and the
quantiles); :func:`summarize_by` groups records (e.g. per flock size) into means.

**State-only episodes** (``state_only=True`` of :func:`run_episode` and
:func:`run_episodes_batched`): an episode run for its end state alone, such as a policy's
burn-in before its measured episode (:mod:`baselines.evaluate.run`). The env is reset
with its ``state_only`` option (:mod:`flockenv.env.flock`, Starting State): no ``xi``
(the ``O(N^2)`` pair pass) and no rewards, the same trajectory and end state bit for bit,
and the record holds only :data:`STATE_ONLY_KEYS`. The policy sees the same observations
(none is computed from ``xi`` or the rewards); a policy that reads the env itself (a
factory holding the env, reading ``env.episode.xi``) would see NaN, so such a caller
runs an ordinary episode instead.

**Stacked policies** (:func:`run_episodes_batched`): flocks whose policies share a
:func:`stack_key` get their forces from one call per step for the whole group,
``policies[b0].stack_forces(group_policies, group_observations)``, instead of a call
per flock. A policy opts in with both methods (``stack_key()`` returns a hashable key or
``None``) and guarantees that each force is bitwise what its own call gives, so the
records do not depend on it (:class:`agents.laws.PolynomialLaw` and the baseline
controllers do: their forces are elementwise in the birds). Why: in a lock-step batch
of 27-bird flocks the Python call per flock and step was a quarter of the time.

A policy with a ``check_env(env)`` method (the baseline controllers of
:mod:`baselines.controllers`, and :class:`agents.policies.LoadedPolicy` of one) is asked
before the episode whether it acts for the env: a controller built for another nominal
``v0`` raises ``ValueError`` (``baselines.check_controller``) instead of running an
episode with the wrong forces. Other policies are not checked.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np


def check_policy(policy: Callable[[np.ndarray], np.ndarray], env: Any) -> None:
    """Call ``policy.check_env(env)`` where the policy has that method (module docstring).

    Raises:
        ValueError: the policy refuses the env (a controller built for another ``v0``).
    """
    check = getattr(policy, "check_env", None)
    if callable(check):
        check(env)


def stack_key(policy: Any) -> Any:
    """The policy's lock-step stacking key (module docstring), or ``None`` if it has none.

    A policy stacks when it has both ``stack_key()`` and ``stack_forces(policies, obs)``
    and the key is not ``None``.
    """
    key_fn = getattr(policy, "stack_key", None)
    if not callable(key_fn) or not callable(getattr(policy, "stack_forces", None)):
        return None
    return key_fn()


#: Bin edges of the single-bird speed histogram (units of v0_i).
SPEED_BINS = np.linspace(0.0, 2.0, 201)

#: The record of a state-only episode (module docstring): how long it ran and how it ended.
STATE_ONLY_KEYS = ("steps", "terminated", "truncated", "N", "L")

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
        self.record(info["xi_over_L"], info["xi_age"] == 0)

    def record(self, xi_over_l: float, refreshed: bool) -> None:
        """One step's ``xi / L`` (``refreshed``: xi was recomputed on this step)."""
        if refreshed:
            self.values.append(xi_over_l)
        self.in_force = float(xi_over_l)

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
        h = self.step_xi(k, info["xi_over_L"], info["xi_age"] == 0)
        self.s[h] += info["s_over_v0"]
        self.n[h] += 1

    def step_xi(self, k: int, xi_over_l: float, refreshed: bool) -> int:
        """The ``xi`` part of step ``k`` (the second half opens with the value in force).

        Returns:
            The half (0 or 1) that step ``k`` belongs to.
        """
        h = int(k >= self.half)
        if h and self.xi[1] is None:
            self.xi[1] = _XiTracker(self.xi[0].in_force)
        self.xi[h].record(xi_over_l, refreshed)
        return h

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
    state_only: bool = False,
) -> dict[str, Any]:
    """One episode of ``policy`` on a :class:`~flockenv.env.flock.FlockParallelEnv`.

    Args:
        policy: observations ``(N, k)`` -> forces ``(N, 1)`` or ``(N,)``.
        env: the env (its ``max_cycles`` sets the episode length).
        seed: reset seed (physics noise and snapshot choice).
        options: reset options (``{"snapshot_index": k}``, ``{"state": ...}``).
        accumulators: extra statistics (module docstring); :class:`EpisodeMeans` is
            always computed.
        state_only: run it for its end state only (module docstring): no ``xi``, no
            rewards, the same trajectory; the record holds :data:`STATE_ONLY_KEYS`.

    Returns:
        The merged records of :class:`EpisodeMeans` and ``accumulators``; a terminated
        (unstable) episode is averaged over the steps it ran. With ``state_only``: the
        :data:`STATE_ONLY_KEYS` of the episode.

    Raises:
        ValueError: ``policy`` refuses ``env`` (:func:`check_policy`: a controller built
            for another ``v0``), or ``state_only`` with ``accumulators`` (they have no
            rewards or ``xi`` to read).
    """
    check_policy(policy, env)
    if state_only:
        if tuple(accumulators):
            raise ValueError("run_episode: a state_only episode takes no accumulators")
        return _run_state_only(policy, env, seed, options)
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


def _run_state_only(
    policy: Callable[[np.ndarray], np.ndarray], env: Any, seed: int | None, options: dict | None
) -> dict[str, Any]:
    # run_episode's loop with the env's state_only reset option and no accumulator.
    obs, _ = env.reset_array(seed=seed, options={**(options or {}), "state_only": True})
    k = 0
    while True:
        obs, _, term, trunc, _ = env.step_array(policy(obs))
        k += 1
        if term or trunc:
            break
    return _state_record(env, k, term, trunc)


def _state_record(env: Any, steps: int, term: bool, trunc: bool) -> dict[str, Any]:
    # The STATE_ONLY_KEYS record, with EpisodeMeans's types.
    rec = (int(steps), bool(term), bool(trunc), int(env.n_birds), float(env.length))
    return dict(zip(STATE_ONLY_KEYS, rec, strict=True))


#: Per-env layout attributes the lock-step bookkeeping of
#: :func:`run_episodes_batched` takes from the first env for every flock (its
#: observation columns, clip bounds and dtype): they must agree between the envs.
_SHARED_LAYOUT = ("features", "obs_dtype", "speed_obs_max")


def _check_batch(envs: Sequence[Any]) -> None:
    # The bookkeeping writes every flock's observations with env 0's columns, bounds
    # and dtype, and each env must own its simulation (one flock per env).
    seen: dict[int, int] = {}
    for b, env in enumerate(envs):
        if id(env) in seen:
            raise ValueError(
                f"envs[{b}] is envs[{seen[id(env)]}]: each episode needs its own env object"
            )
        seen[id(env)] = b
    e0 = envs[0]
    for b, env in enumerate(envs[1:], start=1):
        for name in _SHARED_LAYOUT:
            x, y = getattr(e0.config, name), getattr(env.config, name)
            if x != y:
                raise ValueError(
                    f"envs[{b}].config.{name}={y!r} differs from envs[0]'s {x!r}: the "
                    "batched episodes share one observation layout"
                )


def run_episodes_batched(
    policies: Sequence[Callable[[np.ndarray], np.ndarray]],
    envs: Sequence[Any],
    seeds: Sequence[int | None],
    options: Sequence[dict | None] | None = None,
    half_steps: Sequence[int] | None = None,
    state_only: bool = False,
) -> list[dict[str, Any]]:
    """Episodes of several envs in lock step: batched physics, vectorised bookkeeping.

    Env ``b`` runs ``policies[b]`` from ``reset_array(seed=seeds[b], options=options[b])``
    until its episode ends, exactly as :func:`run_episode` would run it alone; every
    record is bitwise that :func:`run_episode` record (:class:`EpisodeMeans`, plus
    :class:`HalfMeans` when ``half_steps`` is given).
    Per step the physics of all running flocks is one
    :class:`~flockenv.sim.BatchSimulation` call (:class:`flockenv.env.batch.LockstepPhysics`)
    and the post-physics part of the step -- observations, rewards, team infos --
    and the episode sums are done for all served flocks at once
    (:class:`flockenv.env.batch.LockstepBookkeeping`), as in
    :class:`flockenv.wrappers.FlockVecEnv`. An env whose episode has ended is stepped
    zero times from then on (its state stays that of its last step).

    Flocks the vectorised bookkeeping cannot serve exactly
    (:func:`flockenv.env.batch.vectorised_support`: ``credit`` other than ``"team"``,
    a ``render_mode``, an observation feature the kernel lacks, a ``step_array``
    replaced on the instance) still take the batched physics but run their env's own
    ``step_array`` on their view of the batch, so their records are exact too.

    After the call each env holds its own :class:`~flockenv.sim.Simulation` again
    (the final state), as after :func:`run_episode`.

    Args:
        policies: per env, observations ``(N_b, k)`` -> forces ``(N_b, 1)`` or ``(N_b,)``.
        envs: distinct :class:`~flockenv.env.flock.FlockParallelEnv` objects (sizes and
            physics may differ; ``features``, ``obs_dtype`` and ``speed_obs_max`` must
            agree).
        seeds: per env, the reset seed.
        options: per env, the reset options (``None``: none for any env).
        half_steps: per env, the ``steps`` of a :class:`HalfMeans` accumulator whose
            fields join the record (``None``: no half means).
        state_only: run every episode for its end state only (module docstring), as
            :func:`run_episode` with ``state_only=True``: no ``xi``, no rewards, no
            episode sums.

    Returns:
        Per env, in input order, the :class:`EpisodeMeans` record of its episode
        (merged with its :class:`HalfMeans` record when ``half_steps`` is given); with
        ``state_only``, its :data:`STATE_ONLY_KEYS`.

    Raises:
        ValueError: the sequences differ in length, an env appears twice, the envs
            differ in a shared layout field (naming the env index and the field), a
            policy refuses its env (:func:`check_policy`, naming the index), or a
            policy returns a wrong shape or a non-finite force (naming the env index),
            or ``state_only`` with ``half_steps``.
    """
    from flockenv.env.batch import LockstepBookkeeping, LockstepPhysics
    from flockenv.env.features import clip_actions

    n_envs = len(envs)
    if options is None:
        options = [None] * n_envs
    halves = half_steps is not None
    if half_steps is None:
        half_steps = [0] * n_envs
    if not len(policies) == len(seeds) == len(options) == len(half_steps) == n_envs:
        raise ValueError(
            f"run_episodes_batched: {len(policies)} policies, {n_envs} envs, {len(seeds)} "
            f"seeds, {len(options)} options and {len(half_steps)} half_steps: need one of "
            "each per episode"
        )
    if state_only and halves:
        raise ValueError("run_episodes_batched: a state_only episode takes no half_steps")
    if n_envs == 0:
        return []
    envs = list(envs)
    _check_batch(envs)
    for b, (policy, env) in enumerate(zip(policies, envs, strict=True)):
        try:
            check_policy(policy, env)
        except ValueError as exc:
            raise ValueError(f"policies[{b}] on envs[{b}]: {exc}") from exc
    means = [EpisodeMeans() for _ in envs]
    half_of = [HalfMeans(h) for h in half_steps]
    obs_of: list[np.ndarray] = []
    for env, acc, half, seed, opt in zip(envs, means, half_of, seeds, options, strict=True):
        if state_only:
            obs, _ = env.reset_array(seed=seed, options={**(opt or {}), "state_only": True})
        else:
            obs, info = env.reset_array(seed=seed, options=opt)
            acc.reset(env, obs, info)
            half.reset(env, obs, info)
        obs_of.append(obs)
    physics = LockstepPhysics(envs)
    physics.attach_all()
    book = LockstepBookkeeping(physics)
    sizes = [int(e.n_birds) for e in envs]
    off = np.zeros(n_envs + 1, dtype=np.int64)
    off[1:] = np.cumsum(sizes)
    slices = [slice(int(off[b]), int(off[b + 1])) for b in range(n_envs)]
    n_tot = int(off[-1])
    k_obs = int(envs[0].layout.size)
    obs_dtype = envs[0].layout.dtype
    forces = np.zeros(n_tot)
    running = np.ones(n_envs, dtype=bool)
    # Running episode sums of the served flocks, one row per flock: EpisodeMeans.step
    # as array operations in its order (the same IEEE additions, so the same sums).
    ep_steps = np.zeros(n_envs, dtype=np.int64)
    ep_reward = np.zeros(n_envs)
    ep_sums = np.zeros((n_envs, len(STEP_MEAN_KEYS)))
    ep_s_sq = np.zeros(n_envs)
    ep_xi_in_force = np.zeros(n_envs)
    owned = np.zeros(n_envs, dtype=bool)  # flock b's EpisodeMeans is behind the arrays
    # HalfMeans of every flock (served or not): its two s sums live in these arrays
    # (the same additions as HalfMeans.step); its xi part is HalfMeans.step_xi, called
    # only on refreshes, at the half-way step and at the end.
    half_at = np.array([h.half for h in half_of], dtype=np.int64)
    half_s = np.zeros((n_envs, 2))
    half_n = np.zeros((n_envs, 2), dtype=np.int64)
    ends: dict[int, tuple[bool, bool]] = {}  # state_only: how each episode ended

    def pull(b: int) -> None:
        acc = means[b]
        ep_steps[b] = acc.steps
        ep_reward[b] = acc.reward_sum
        ep_sums[b] = [acc.sums[key] for key in STEP_MEAN_KEYS]
        ep_s_sq[b] = acc.s_sq
        ep_xi_in_force[b] = acc.xi.in_force
        owned[b] = True

    def push(b: int) -> EpisodeMeans:
        acc = means[b]
        if owned[b]:
            acc.steps = int(ep_steps[b])
            acc.reward_sum = float(ep_reward[b])
            acc.sums = dict(zip(STEP_MEAN_KEYS, ep_sums[b].tolist(), strict=True))
            acc.s_sq = float(ep_s_sq[b])
            acc.xi.in_force = float(ep_xi_in_force[b])
            owned[b] = False
        return acc

    def add_sums(res: Any) -> None:
        # EpisodeMeans.step and HalfMeans.step of the flocks served by one step.
        fl = res.flocks
        for b in fl[~owned[fl]].tolist():
            pull(b)
        cols = res.columns
        if halves:
            k_fl = ep_steps[fl]  # this step's index k, as run_episode counts it
            h_fl = (k_fl >= half_at[fl]).astype(np.int64)
            half_s[fl, h_fl] += cols["s_over_v0"][fl]
            half_n[fl, h_fl] += 1
            # The xi trackers are touched only where this step refreshed xi or
            # opens the second half; the value in force between those steps is
            # ep_xi_in_force's (EpisodeMeans's tracker sees the same values).
            fresh = cols["xi_age"][fl] == 0
            for b in fl[fresh | (k_fl == half_at[fl])].tolist():
                k_b = int(ep_steps[b])
                if k_b == half_at[b]:  # the first half's last value in force
                    half_of[b].xi[0].in_force = float(ep_xi_in_force[b])
                xi_b = float(cols["xi_over_L"][b])
                half_of[b].step_xi(k_b, xi_b, bool(cols["xi_age"][b] == 0))
        ep_steps[fl] += 1
        ep_reward[fl] += res.reward_mean[fl]
        for j, key in enumerate(STEP_MEAN_KEYS):
            ep_sums[fl, j] += cols[key][fl]
        s = cols["s_over_v0"][fl]
        ep_s_sq[fl] += s * s
        xi_l = cols["xi_over_L"]
        for b in fl[cols["xi_age"][fl] == 0].tolist():  # xi refreshed on this step
            means[b].xi.values.append(float(xi_l[b]))
        ep_xi_in_force[fl] = xi_l[fl]

    # Flocks whose policies stack (module docstring) get one policy call per group.
    keys = [stack_key(p) for p in policies]
    group_of: dict[Any, list[int]] = {}
    for b, key in enumerate(keys):
        if key is not None:
            group_of.setdefault(key, []).append(b)

    def take(b: int, out: Any, actions: dict[int, np.ndarray]) -> None:
        a = np.asarray(out, dtype=np.float64)
        n = sizes[b]
        if a.shape not in ((n,), (n, 1)):
            raise ValueError(
                f"envs[{b}]: policy returned shape {a.shape}, expected ({n},) or ({n}, 1)"
            )
        a = a.reshape(n)
        # The env's own clip (its step_array re-checks the forces the batch used).
        bad = clip_actions(a, float(envs[b].config.a_max), forces[slices[b]])
        if bad >= 0:
            raise ValueError(f"envs[{b}]: action of bird_{bad} is not finite: {a[bad]!r}")
        actions[b] = a

    try:
        while running.any():
            live = np.flatnonzero(running).tolist()
            actions: dict[int, np.ndarray] = {}
            for members in group_of.values():
                group = [b for b in members if running[b]]
                if len(group) > 1:
                    outs = policies[group[0]].stack_forces(
                        [policies[b] for b in group], [obs_of[b] for b in group]
                    )
                    if len(outs) != len(group):
                        raise ValueError(
                            f"envs[{group[0]}]: stack_forces returned {len(outs)} force "
                            f"arrays for {len(group)} flocks"
                        )
                    for b, out in zip(group, outs, strict=True):
                        take(b, out, actions)
            for b in live:
                if b not in actions:
                    take(b, policies[b](obs_of[b]), actions)
            # The running flocks only: an ended flock takes 0 steps, so it neither costs
            # time nor reports a new instability.
            physics.advance(forces, running)
            served = book.served()
            ended: list[tuple[int, bool, bool]] = []
            if served:
                obs_all = np.empty((n_tot, k_obs), dtype=obs_dtype)  # fresh, as step_array's
                res = book.step(served, obs_all)
                if state_only:  # the step counts only: no sums of rewards or xi
                    ep_steps[res.flocks] += 1
                else:
                    add_sums(res)
                for b in served:
                    obs_of[b] = obs_all[slices[b]]
                    if res.terminated[b] or res.truncated[b]:
                        ended.append((b, bool(res.terminated[b]), bool(res.truncated[b])))
                        if halves:  # the open half's value in force at the end
                            k_end = int(ep_steps[b]) - 1
                            half_of[b].step_xi(k_end, float(ep_xi_in_force[b]), False)
            for b in sorted(set(live) - set(served)):
                # Not served by the bookkeeping: the env's own step on its view.
                if state_only:
                    o, _, term, trunc, _ = envs[b].step_array(actions[b])
                    ep_steps[b] += 1
                    book.sync(b)
                    obs_of[b] = o
                    if term or trunc:
                        ended.append((b, bool(term), bool(trunc)))
                    continue
                acc = push(b)
                o, r, term, trunc, info = envs[b].step_array(actions[b])
                if halves:
                    xi_b = float(info["xi_over_L"])
                    h = half_of[b].step_xi(acc.steps, xi_b, info["xi_age"] == 0)
                    half_s[b, h] += info["s_over_v0"]
                    half_n[b, h] += 1
                acc.step(acc.steps, o, r, info)
                book.sync(b)
                obs_of[b] = o
                if term or trunc:
                    ended.append((b, bool(term), bool(trunc)))
            for b, term, trunc in ended:
                if state_only:
                    ends[b] = (term, trunc)
                else:
                    push(b).end(term, trunc)
                running[b] = False
    finally:
        # Give each env its own Simulation (the final state) and moving averages back,
        # so it no longer aliases the batch's buffers (as after run_episode).
        for b, env in enumerate(envs):
            env.sim = physics._own_sim(b)
            env.share_speed_averages(None)
    if state_only:
        return [_state_record(envs[b], int(ep_steps[b]), *ends[b]) for b in range(n_envs)]
    records = [push(b).result() for b in range(n_envs)]
    if halves:
        for b, rec in enumerate(records):
            hm = half_of[b]
            hm.s = [float(half_s[b, 0]), float(half_s[b, 1])]
            hm.n = [int(half_n[b, 0]), int(half_n[b, 1])]
            rec.update(hm.result())
    return records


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
    "run_episodes_batched",
    "summarize_by",
]
