r"""Credit diagnostics: what a per-bird reward can and cannot tell a bird about its action.

Four measurements on the ``flock_v1`` task (``python -m agents.diagnostics.credit``,
``docs/studies/learning/figures/learning_v1/``):

**Kick response** (:func:`kick_response`, ``kick_response.csv``): how long a bird's own speed
change stays its own. The removal counterfactual of difference credit sees the bird's
*current* state; the team objective sees the group speed. Paired runs: the same env, seed
and controller twice (the noise is counter-based per bird, so both runs draw the same
numbers), and in the second run bird 0's force raised by ``kick / h`` for one decision
(``h = substeps * dt``: its speed gains ``kick``). Per decision ``k`` after the kick,
averaged over seeds, in units of the kick:

* ``own`` = ``[(|v_0| - s)_kicked - (|v_0| - s)_plain] / kick``: what bird 0 still
  carries of it (what removal credit sees);
* ``group`` = ``N [s_kicked - s_plain] / kick``: what the flock still carries of it
  (what the drift term of the team reward sees).

The alignment term ``-J sum_j n_ij (v_i - v_j)`` conserves ``sum_j v_j``, so ``group``
starts at 1 and decays only through the speed control of all birds, while ``own``
relaxes at the alignment rate ``~ J n_c``.

**Credit spread** (:func:`credit_spread`, ``credit_spread.csv``): the standard deviation
over birds of each part of the per-bird reward (``credit_corr``, ``credit_drift`` of the
env's infos) on thermalised flocks, i.e. how much of a bird's reward differs from its
flockmates' at one step; averaged over steps and seeds.

**Credit memory** (:func:`credit_autocorrelation`, ``credit_autocorr.csv``): how long a
bird's credit stays the same, i.e. how much of a bird's future reward its present state
predicts (all a critic can remove). Per part (``credit_corr``, ``credit_drift``), the
autocorrelation over birds of the per-refresh values at lags of whole ``xi`` refreshes
(each bird's own mean removed), under marginal control ``lam = 0.01``:
:func:`lag_autocorrelation`.

**Gradient check** (:func:`gradient_check`, ``gradient_check.csv``): does a credit's
policy gradient point where the team objective's gradient points, in the PPO training
env (warm-start snapshots, 50-unit episodes)? Every bird's force is a base controller plus
Gaussian exploration ``eps ~ N(0, sigma^2)`` (PPO's untrained policy: ``sigma = 1e-3``,
0.5 action units at ``action_scale = 0.002``). For a policy mean ``mu_i = b + c (u_i - 1)``
(``u_i = |v_i| / v0_i``), the score-function (REINFORCE) estimates of the credit return's
gradient are

.. math::

    \hat g_b = \langle \epsilon_{i,t}\, G_{i,t} \rangle / \sigma^2, \qquad
    \hat g_c = \langle \epsilon_{i,t} (u_{i,t} - 1)\, G_{i,t} \rangle / \sigma^2,
    \qquad G_{i,t} = \sum_{k \ge 0} \gamma^k r_{i,t+k}

(to the episode's end; ``gamma = 1`` and PPO's 0.99), averaged over birds and
decisions, with standard errors over episodes. ``G`` is taken relative to the same
episode run without exploration (same seed, so the same snapshot and env noise): a
baseline independent of ``eps``, so the estimates stay unbiased, that removes everything
the two runs share -- the best a critic could do, so the noise left is a lower bound on
what PPO's advantages carry. The truth they should estimate is the
derivative of the episode-mean team reward when *every* bird's mean moves, measured by
central finite differences with the same exploration draws and env noise (common random
numbers): ``fd_b``, ``fd_c``. A bird's own score estimates the derivative for its own
mean only, so with ``gamma = 1`` a factored credit scaled by ``N`` (``"difference"``,
``"impulse"``: ``N D_i``) estimates ``fd`` itself, and ``"team"`` estimates ``fd / N``;
the sign is what matters for learning. ``start_drift`` is ``s_avg / v0 - 1`` at the
reset (the snapshot's group speed: the moving average the drift term charges starts
there).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: The env settings of the measurement: the PPO training env of ``flock_v1``
#: (``docs/studies/learning/configs/train/flock_v1_difference.yaml``: 10 physics steps per
#: decision, warm start under marginal ``lam = 0.01``), ``xi`` not needed.
ENV_DEFAULTS: dict[str, Any] = {
    "substeps": 10,
    "corr_every": 10**6,
    "corr_method": "exact",
    "warm_start": "marginal",
    "warm_start_lam": 0.01,
    "warm_start_time": 200.0,
    "n_snapshots": 1,
    "features": [],
}


def kick_response(
    box: Sequence[int],
    seeds: Sequence[int],
    decisions: int = 300,
    kick: float = 0.005,
    lam: float = 0.01,
    env_kwargs: dict[str, Any] | None = None,
) -> list[dict[str, float]]:
    """Mean response of bird 0's own offset and of ``N`` x the group speed to one kick.

    Args:
        box: flock box (sides, lattice spacing 1).
        seeds: paired-run seeds (each gives one plain and one kicked run).
        decisions: env steps recorded after the kick (the kick is in the first).
        kick: speed given to bird 0 (length/time; 0.005 = 5 % of ``flock_v1``'s ``v0``).
        lam: the marginal controller every bird runs (1/time).
        env_kwargs: overrides of :data:`ENV_DEFAULTS` (``flockenv.flock_v1`` env options).

    Returns:
        One row per decision: ``decision, t`` (time since the kick began), ``own, own_se,
        group, group_se`` (means over seeds and their standard errors; units of ``kick``).

    Raises:
        ValueError: fewer than 2 seeds, ``decisions < 1`` or ``kick <= 0``.
    """
    from baselines import MarginalController
    from flockenv import flock_v1

    if len(seeds) < 2 or decisions < 1 or not kick > 0:
        raise ValueError(
            f"kick_response: needs >= 2 seeds, decisions >= 1 and kick > 0; got "
            f"{len(seeds)} seeds, decisions={decisions}, kick={kick}"
        )
    kw = {**ENV_DEFAULTS, **(env_kwargs or {}), "box": tuple(int(b) for b in box)}
    kw["max_cycles"] = decisions + 1
    per_seed = []
    h = 0.0
    for seed in seeds:
        runs = []
        for k_scale in (0.0, 1.0):
            env = flock_v1.parallel_env(**kw)
            h = env.config.substeps * env.config.dt
            obs, _ = env.reset_array(seed=int(seed))
            pol = MarginalController(lam, v0=env.config.v0)
            rows = np.empty((decisions, 2))
            for k in range(decisions):
                a = pol(obs)
                if k == 0:
                    a[0, 0] += k_scale * kick / h
                obs, *_ = env.step_array(a)
                sp = np.sqrt(np.einsum("ij,ij->i", env.sim.vel, env.sim.vel))
                rows[k] = sp[0] - sp.mean(), sp.mean()
            runs.append(rows)
        diff = (runs[1] - runs[0]) / kick
        diff[:, 1] *= env.n_birds
        per_seed.append(diff)
    arr = np.array(per_seed)  # (seeds, decisions, 2)
    mean = arr.mean(axis=0)
    se = arr.std(axis=0, ddof=1) / np.sqrt(arr.shape[0])
    return [
        {
            "decision": k + 1,
            "t": (k + 1) * h,
            "own": float(mean[k, 0]),
            "own_se": float(se[k, 0]),
            "group": float(mean[k, 1]),
            "group_se": float(se[k, 1]),
        }
        for k in range(decisions)
    ]


def _reset(env: Any, seed: int, start_speed: float | None = None) -> np.ndarray:
    """Reset ``env`` with ``seed``; with ``start_speed``, at that group speed.

    ``start_speed`` (units of the mean ``v0``) multiplies every velocity of the warm-start
    snapshot by one factor, so that the group speed ``s`` starts at ``start_speed * v0``:
    a flock that is fast (``> 1``) or slow (``< 1``) by construction, whatever speed the
    snapshot itself has (at ``N = 27`` a thermalised marginal flock may sit anywhere from
    0.6 to 1.0 ``v0``). Positions, directions, the birds' relative speeds and the noise
    stream are the snapshot's: it is a second reset from the first one's state, so the
    same seed gives the same episode. Returns the observations.

    Raises:
        ValueError: ``start_speed`` not finite and positive.
    """
    obs, _ = env.reset_array(seed=int(seed))
    if start_speed is not None:
        if not (math.isfinite(start_speed) and start_speed > 0):
            raise ValueError(f"start_speed: must be finite and > 0, got {start_speed}")
        state = env.sim.get_state()
        s = float(np.linalg.norm(state.vel, axis=1).mean())
        state.vel[:] *= start_speed * float(np.mean(state.v0)) / s
        obs, _ = env.reset_array(seed=int(seed), options={"state": state})
    return obs


def _credit_parts(
    kw: dict[str, Any],
    seed: int,
    lam: float,
    decisions: int,
    every: int,
    start_speed: float | None = None,
) -> tuple[Any, np.ndarray, np.ndarray]:
    """One flock_v1 episode under marginal control ``lam``: the per-bird credit parts.

    The start is the warm-start snapshot, at group speed ``start_speed * v0`` if given
    (:func:`_reset`).

    Returns:
        ``(env, corr, drift)``: the env, and ``credit_corr`` / ``credit_drift`` of its
        infos after every ``every``-th of ``decisions`` env steps, ``(decisions // every, N)``.
    """
    from baselines import MarginalController
    from flockenv import flock_v1

    env = flock_v1.parallel_env(**kw)
    obs = _reset(env, seed, start_speed)
    pol = MarginalController(lam, v0=env.config.v0)
    corr, drift = [], []
    for t in range(decisions):
        obs, _, _, _, info = env.step_array(pol(obs))
        if (t + 1) % every == 0:  # with every = corr_every: the steps that refreshed xi
            corr.append(np.array(info["credit_corr"], dtype=np.float64))
            drift.append(np.array(info["credit_drift"], dtype=np.float64))
    return env, np.array(corr), np.array(drift)


def credit_spread(
    box: Sequence[int],
    seeds: Sequence[int],
    credit: str = "difference",
    steps: int = 100,
    lam: float = 0.01,
    env_kwargs: dict[str, Any] | None = None,
    start_speed: float | None = None,
) -> dict[str, float]:
    """Bird-to-bird spread of the two parts of the per-bird reward under ``credit``.

    Every bird runs marginal control ``lam`` from the warm start; ``xi`` (and with it the
    correlation part) is refreshed every env step here, so every step is a fresh sample.

    Args:
        box: flock box.
        seeds: episode seeds.
        credit: ``"difference"`` or ``"impulse"``.
        steps: env steps per seed.
        lam: the marginal controller's amplitude (1/time).
        env_kwargs: overrides of :data:`ENV_DEFAULTS`.
        start_speed: the group speed to start from, units of ``v0`` (every velocity of
            the warm-start snapshot scaled by one factor: :func:`_reset`; ``None``: the
            snapshot as it is).

    Returns:
        ``corr_sd, drift_sd`` (mean over steps and seeds of the standard deviation over
        birds of ``credit_corr`` and ``credit_drift``), ``corr_mean, drift_mean`` (their
        means over birds, steps and seeds), ``N``.

    Raises:
        ValueError: ``credit`` is ``"team"`` (no per-bird parts) or ``steps < 1``.
    """
    if credit == "team" or steps < 1 or not seeds:
        raise ValueError(
            f"credit_spread: needs a per-bird credit ('difference', 'impulse'), steps >= 1 "
            f"and seeds; got credit={credit!r}, steps={steps}, {len(seeds)} seeds"
        )
    kw = {**ENV_DEFAULTS, **(env_kwargs or {}), "box": tuple(int(b) for b in box)}
    kw.update(credit=credit, corr_every=1, max_cycles=steps + 1)
    corr_sd, drift_sd, corr_m, drift_m = [], [], [], []
    n = 0
    for seed in seeds:
        env, corr, drift = _credit_parts(kw, seed, lam, steps, 1, start_speed)
        n = env.n_birds
        for c, d in zip(corr, drift, strict=True):
            corr_sd.append(c.std())
            drift_sd.append(d.std())
            corr_m.append(c.mean())
            drift_m.append(d.mean())
    return {
        "N": n,
        "corr_sd": float(np.mean(corr_sd)),
        "drift_sd": float(np.mean(drift_sd)),
        "corr_mean": float(np.mean(corr_m)),
        "drift_mean": float(np.mean(drift_m)),
    }


def lag_autocorrelation(x: np.ndarray, lag: int) -> float:
    """Autocorrelation at ``lag`` of ``x`` ``(T, N)``: N series, each about its own mean.

    ``sum_{t,i} y_{t,i} y_{t+lag,i} / sqrt(sum y_{t,i}^2 sum y_{t+lag,i}^2)`` over the
    ``T - lag`` overlapping samples of every series, with ``y`` = ``x`` minus the mean of
    its column (pooled Pearson correlation of the lagged pairs).

    Raises:
        ValueError: ``x`` not 2-D, or ``lag`` not in ``[0, T - 2]``.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or not 0 <= lag <= x.shape[0] - 2:
        raise ValueError(
            f"lag_autocorrelation: needs a (T, N) array and 0 <= lag <= T - 2; got shape "
            f"{x.shape}, lag={lag}"
        )
    y = x - x.mean(axis=0)
    a, b = y[: y.shape[0] - lag], y[lag:]
    return float(np.sum(a * b) / math.sqrt(np.sum(a * a) * np.sum(b * b)))


def credit_autocorrelation(
    box: Sequence[int],
    seeds: Sequence[int],
    credit: str = "impulse",
    refreshes: int = 200,
    lags: Sequence[int] = (1, 2, 5, 10, 20),
    lam: float = 0.01,
    env_kwargs: dict[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """How long each part of a bird's credit keeps its value (module docstring).

    Every bird runs marginal control ``lam`` from the warm start, with the training env's
    ``xi`` cadence (``corr_every = 10`` decisions, one time unit at ``substeps = 10``); the
    per-bird parts ``credit_corr`` and ``credit_drift`` are recorded once per refresh.

    Args:
        box: flock box.
        seeds: episode seeds (one episode each; the autocorrelation pools them).
        credit: ``"difference"`` or ``"impulse"``.
        refreshes: ``xi`` refreshes per episode.
        lags: lags in refreshes (each < ``refreshes - 1``).
        lam: the marginal controller's amplitude (1/time).
        env_kwargs: overrides of :data:`GRADIENT_ENV`.

    Returns:
        One row per part and lag: ``part, lag, lag_t`` (time units), ``acf`` (pooled over
        seeds: the mean of the per-seed :func:`lag_autocorrelation`), ``acf_se`` (over
        seeds; 0 for one seed), ``sd`` (mean standard deviation over birds at a refresh),
        ``N``, ``seeds``.

    Raises:
        ValueError: ``credit`` is ``"team"``, no seeds, or a lag out of range.
    """
    if credit == "team" or not seeds or not lags or max(lags) > refreshes - 2 or min(lags) < 1:
        raise ValueError(
            f"credit_autocorrelation: needs a per-bird credit ('difference', 'impulse'), seeds "
            f"and lags in [1, refreshes - 2]; got credit={credit!r}, {len(seeds)} seeds, "
            f"lags={list(lags)}, refreshes={refreshes}"
        )
    kw = {**GRADIENT_ENV, **(env_kwargs or {}), "box": tuple(int(b) for b in box)}
    every = int(kw["corr_every"])
    kw.update(credit=credit, max_cycles=refreshes * every + 1)
    series: dict[str, list[np.ndarray]] = {"corr": [], "drift": []}
    n, h = 0, 0.0
    for seed in seeds:
        env, corr, drift = _credit_parts(kw, seed, lam, refreshes * every, every)
        n, h = env.n_birds, env.config.substeps * env.config.dt  # time units per decision
        series["corr"].append(corr)
        series["drift"].append(drift)
    out = []
    for part, xs in series.items():
        sd = float(np.mean([x.std(axis=1).mean() for x in xs]))
        for lag in lags:
            acfs = np.array([lag_autocorrelation(x, int(lag)) for x in xs])
            se = float(acfs.std(ddof=1) / math.sqrt(len(acfs))) if len(acfs) > 1 else 0.0
            out.append(
                {
                    "part": part,
                    "lag": int(lag),
                    "lag_t": float(lag * every * h),
                    "acf": float(acfs.mean()),
                    "acf_se": se,
                    "sd": sd,
                    "N": n,
                    "seeds": len(seeds),
                }
            )
    return out


#: :func:`gradient_check`'s env: the PPO training env of ``flock_v1`` (xi every 10
#: decisions, 8 warm-start snapshots, 500-decision episodes).
GRADIENT_ENV: dict[str, Any] = {**ENV_DEFAULTS, "corr_every": 10, "n_snapshots": 8}


def _discounted(r: np.ndarray, gamma: float) -> np.ndarray:
    # G_t = r_t + gamma G_{t+1} along axis 0 (decisions), to the end of the episode.
    g = np.empty_like(r)
    acc = np.zeros(r.shape[1:])
    for t in range(r.shape[0] - 1, -1, -1):
        acc = r[t] + gamma * acc
        g[t] = acc
    return g


def _episode(
    kw: dict[str, Any],
    seed: int,
    eps: np.ndarray,
    base_lam: float | None,
    shift: tuple[float, float],
    start_speed: float | None = None,
) -> dict[str, np.ndarray]:
    # One episode: forces base(obs) + eps[t] + b + c (u - 1); per-decision rewards (T, N),
    # own speeds u (T, N) at decision time, team rewards (T,), s_avg / v0 - 1 at the reset.
    from baselines import MarginalController, ZeroController
    from flockenv import flock_v1

    env = flock_v1.parallel_env(**kw)
    v0 = env.config.v0
    base = ZeroController() if base_lam is None else MarginalController(base_lam, v0=v0)
    obs = _reset(env, seed, start_speed)
    start = float(env._speed_avg.mean() / env._v0_bar - 1.0)
    b, c = shift
    t_n, n = eps.shape
    rew, speed, team = np.empty((t_n, n)), np.empty((t_n, n)), np.empty(t_n)
    for t in range(t_n):
        u = obs[:, 0].astype(np.float64)
        f = np.asarray(base(obs), dtype=np.float64).reshape(n) + eps[t] + b + c * (u - 1.0)
        obs, r, term, _, info = env.step_array(f.reshape(n, 1))
        if term:
            raise RuntimeError(f"gradient_check: seed {seed}: the flock became unstable")
        rew[t], speed[t], team[t] = r, u, info["team_reward"]
    return {"rew": rew, "u": speed, "team": team, "start": np.array(start)}


def gradient_check(
    box: Sequence[int],
    seeds: Sequence[int],
    credits: Sequence[str] = ("team", "difference", "impulse"),
    sigma: float = 1.0e-3,
    decisions: int = 500,
    gamma: float = 0.99,
    fd_bias: float = 2.0e-4,
    fd_slope: float = 2.0e-3,
    base_lam: float | None = None,
    env_kwargs: dict[str, Any] | None = None,
    start_speed: float | None = None,
) -> list[dict[str, Any]]:
    """Score-function gradients of each credit against the team objective's (module docstring).

    Args:
        box: flock box.
        seeds: episode seeds (each: two episodes per credit -- with exploration and its
            baseline without -- and four finite-difference episodes; the exploration
            draws come from ``default_rng([seed, 7])``).
        credits: the env's ``credit`` values to check.
        sigma: exploration standard deviation (force units, length/time^2).
        decisions: env steps per episode (the training env's ``max_cycles``).
        gamma: PPO's discount (the estimates are given for ``gamma`` and for 1).
        fd_bias: finite-difference step of the shared bias ``b`` (force units).
        fd_slope: finite-difference step of the shared slope ``c`` (force per unit of
            ``u - 1``).
        base_lam: the base controller: marginal ``lam`` (``None``: zero force, the
            untrained policy's mean).
        env_kwargs: overrides of :data:`GRADIENT_ENV` (e.g. ``{"w_corr": 0.0}``).
        start_speed: every episode starts from its warm-start snapshot with all
            velocities scaled to this group speed (units of ``v0``; :func:`_reset`;
            ``None``: the snapshot as it is).

    Returns:
        One row per credit: ``credit, N, episodes``, ``g_bias, g_bias_se, g_slope,
        g_slope_se`` (``gamma``), ``g_bias_1, g_bias_1_se, g_slope_1, g_slope_1_se``
        (undiscounted), ``fd_bias, fd_bias_se, fd_slope, fd_slope_se`` (shared by all
        rows), ``start_drift`` and ``start_drift_se``.

    Raises:
        ValueError: fewer than 2 seeds, no credits, ``decisions < 2``, or a
            non-positive ``sigma`` / finite-difference step.
    """
    if len(seeds) < 2 or not credits or decisions < 2 or min(sigma, fd_bias, fd_slope) <= 0:
        raise ValueError(
            "gradient_check: needs >= 2 seeds, a credit, decisions >= 2 and positive sigma, "
            f"fd_bias, fd_slope; got {len(seeds)} seeds, credits={list(credits)!r}, "
            f"decisions={decisions}, sigma={sigma}, fd_bias={fd_bias}, fd_slope={fd_slope}"
        )
    kw = {**GRADIENT_ENV, **(env_kwargs or {}), "box": tuple(int(b) for b in box)}
    kw["max_cycles"] = int(decisions)
    n_birds = int(np.prod(kw["box"]))
    est: dict[str, list[list[float]]] = {c: [] for c in credits}
    fd, start = [], []
    for seed in seeds:
        eps = np.random.default_rng([int(seed), 7]).normal(0.0, sigma, (decisions, n_birds))
        for credit in credits:
            ep = _episode({**kw, "credit": credit}, seed, eps, base_lam, (0.0, 0.0), start_speed)
            # The baseline: the same episode without exploration (same env noise). It
            # does not depend on eps, so subtracting it leaves the estimates unbiased
            # and removes what is common to both runs (the snapshot, the env noise).
            shadow = _episode(
                {**kw, "credit": credit}, seed, 0.0 * eps, base_lam, (0.0, 0.0), start_speed
            )
            row = []
            for g in (gamma, 1.0):
                ret = _discounted(ep["rew"], g) - _discounted(shadow["rew"], g)
                row += [
                    float(np.mean(eps * ret) / sigma**2),
                    float(np.mean(eps * (ep["u"] - 1.0) * ret) / sigma**2),
                ]
            est[credit].append(row)
        start.append(float(ep["start"]))
        team = {"credit": "team"}
        j = {
            key: _episode({**kw, **team}, seed, eps, base_lam, shift, start_speed)["team"].mean()
            for key, shift in (
                ("b+", (fd_bias, 0.0)),
                ("b-", (-fd_bias, 0.0)),
                ("c+", (0.0, fd_slope)),
                ("c-", (0.0, -fd_slope)),
            )
        }
        fd.append([(j["b+"] - j["b-"]) / (2 * fd_bias), (j["c+"] - j["c-"]) / (2 * fd_slope)])

    def mse(x: Any) -> tuple[np.ndarray, np.ndarray]:
        a = np.asarray(x, dtype=np.float64)
        return a.mean(axis=0), a.std(axis=0, ddof=1) / np.sqrt(a.shape[0])

    fd_m, fd_se = mse(fd)
    st_m, st_se = mse(start)
    rows = []
    for credit in credits:
        m, se = mse(est[credit])
        row: dict[str, Any] = {"credit": credit, "N": n_birds, "episodes": len(seeds)}
        pairs = [
            (k, m, se, j) for j, k in enumerate(("g_bias", "g_slope", "g_bias_1", "g_slope_1"))
        ]
        pairs += [(k, fd_m, fd_se, j) for j, k in enumerate(("fd_bias", "fd_slope"))]
        for key, mean, err, j in pairs:
            row[key], row[f"{key}_se"] = float(mean[j]), float(err[j])
        row["start_drift"], row["start_drift_se"] = float(st_m), float(st_se)
        rows.append(row)
    return rows


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``python -m agents.diagnostics.credit``."""
    p = argparse.ArgumentParser(
        prog="python -m agents.diagnostics.credit", description=__doc__.split("\n")[0]
    )
    p.add_argument(
        "--out", default="docs/studies/learning/figures/learning_v1", help="output folder"
    )
    p.add_argument("--seeds", type=int, default=6, help="paired runs per size")
    p.add_argument("--decisions", type=int, default=300, help="env steps after the kick")
    p.add_argument("--spread-steps", type=int, default=100, help="env steps per spread seed")
    p.add_argument(
        "--gradient-seeds",
        type=int,
        nargs=2,
        default=(16, 6),
        metavar=("N27", "N1024"),
        help="gradient-check episodes per credit at 3^3 and at 64x4x4 (0: skip that size)",
    )
    p.add_argument(
        "--gradient-credits",
        nargs="+",
        default=("team", "difference", "impulse"),
        help="credits of the gradient check",
    )
    p.add_argument(
        "--gradient-w-corr",
        type=float,
        nargs="+",
        default=(1.0, 0.0),
        help="w_corr values of the gradient check (1: the task, 0: its drift term alone)",
    )
    p.add_argument(
        "--gradient-decisions",
        type=int,
        default=500,
        help="decisions per gradient-check episode (500: the training env's 50 time units)",
    )
    p.add_argument(
        "--autocorr-seeds", type=int, default=3, help="episodes per size of the credit memory"
    )
    p.add_argument(
        "--only",
        choices=("kick", "spread", "autocorr", "gradient"),
        nargs="+",
        default=("kick", "spread", "autocorr", "gradient"),
        help="the measurements to run",
    )
    from flockenv.config import add_deprecated_aliases

    add_deprecated_aliases(p)  # --output
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m agents.diagnostics.credit [--out DIR] [--only ...]``: the four measurements.

    Each writes its CSV (``kick_response.csv``, ``credit_spread.csv``,
    ``credit_autocorr.csv``, ``gradient_check.csv``) for both ``flock_v1`` sizes.
    """
    args = build_parser().parse_args(argv)
    if "kick" in args.only:
        _kick_csv(args)
    if "spread" in args.only:
        _spread_csv(args)
    if "autocorr" in args.only:
        _autocorr_csv(args)
    if "gradient" in args.only:
        _gradient_csv(args)
    return 0


def _autocorr_csv(args: argparse.Namespace) -> None:
    from flockenv.paper.reproduce import write_csv

    rows = []
    for box in ((3, 3, 3), (64, 4, 4)):
        label = "x".join(str(b) for b in box)
        res = credit_autocorrelation(box, range(args.autocorr_seeds))
        for r in res:
            rows.append({"box": label, "credit": "impulse", **r})
            print(
                f"{label} {r['part']}: acf {r['acf']:+.3f} +- {r['acf_se']:.3f} after "
                f"{r['lag_t']:g} time units (sd over birds {r['sd']:.3g})"
            )
    header = (
        "# Autocorrelation of each part of the per-bird impulse credit (credit_corr, "
        "credit_drift) between xi refreshes (one per time unit), per bird about its own mean, "
        "pooled over birds; flock_v1's PPO training env under marginal lam = 0.01; acf_se over "
        "episodes; sd: standard deviation over birds at one refresh"
    )
    path = write_csv(Path(args.out) / "credit_autocorr.csv", rows, header)
    print(f"wrote {path}")


def _gradient_csv(args: argparse.Namespace) -> None:
    from flockenv.paper.reproduce import write_csv

    rows = []
    for box, seeds in (((3, 3, 3), args.gradient_seeds[0]), ((64, 4, 4), args.gradient_seeds[1])):
        if seeds == 0:  # this size is not measured
            continue
        label = "x".join(str(b) for b in box)
        for w_corr in args.gradient_w_corr:
            res = gradient_check(
                box,
                range(seeds),
                credits=args.gradient_credits,
                decisions=args.gradient_decisions,
                env_kwargs={"w_corr": w_corr},
            )
            for r in res:
                rows.append({"box": label, "w_corr": w_corr, **r})
                print(
                    f"{label} w_corr={w_corr:g} {r['credit']}: bias {r['g_bias_1']:+.3g} +- "
                    f"{r['g_bias_1_se']:.2g} (gamma 1), {r['g_bias']:+.3g} +- "
                    f"{r['g_bias_se']:.2g} (gamma); slope {r['g_slope_1']:+.3g} +- "
                    f"{r['g_slope_1_se']:.2g}; team fd: bias {r['fd_bias']:+.3g} +- "
                    f"{r['fd_bias_se']:.2g}, slope {r['fd_slope']:+.3g} +- {r['fd_slope_se']:.2g}"
                )
    header = (
        "# Score-function (REINFORCE) gradients of each credit's per-bird return w.r.t. a shared "
        "force bias b and slope c (force = b + c (|v_i|/v0 - 1) + exploration, sigma = 1e-3) "
        "against the team objective's finite differences fd_*, in flock_v1's PPO training env "
        f"(zero base force, {args.gradient_decisions}-decision episodes from the warm-start "
        "snapshots); g_*_1: gamma = 1, g_*: gamma = 0.99; standard errors over episodes"
    )
    path = write_csv(Path(args.out) / "gradient_check.csv", rows, header)
    print(f"wrote {path}")


def _kick_csv(args: argparse.Namespace) -> None:
    from flockenv.paper.reproduce import write_csv

    rows = []
    for box in ((3, 3, 3), (64, 4, 4)):
        res = kick_response(box, range(args.seeds), args.decisions)
        label = "x".join(str(b) for b in box)
        rows += [{"box": label, **r} for r in res]
        for r in res:
            if r["decision"] in (1, 2, 5, 10, 100, 300):
                print(
                    f"{label}: t = {r['t']:5.1f}: own {r['own']:+.3f} +- {r['own_se']:.3f}, "
                    f"N x group {r['group']:+.3f} +- {r['group_se']:.3f}"
                )
    header = (
        f"# Paired-run response to one speed kick of 5 % of v0 given to bird 0 (flock_v1, "
        f"marginal lam = 0.01 for every bird, {args.seeds} seeds): own = what the bird "
        "still carries (|v_0| - s), group = N x the group-speed change; units of the kick"
    )
    path = write_csv(Path(args.out) / "kick_response.csv", rows, header)
    print(f"wrote {path}")


def _spread_csv(args: argparse.Namespace) -> None:
    from flockenv.paper.reproduce import write_csv

    spread = []
    for box in ((3, 3, 3), (64, 4, 4)):
        label = "x".join(str(b) for b in box)
        for credit in ("difference", "impulse"):
            res = credit_spread(box, range(min(args.seeds, 3)), credit, steps=args.spread_steps)
            spread.append({"box": label, "credit": credit, **res})
            print(
                f"{label} {credit}: sd over birds: corr part {res['corr_sd']:.3f}, "
                f"drift part {res['drift_sd']:.3f}"
            )
    header = (
        "# Standard deviation over birds of the two parts of the per-bird reward on thermalised "
        "flock_v1 flocks under marginal lam = 0.01 (xi refreshed every env step), mean over "
        "steps and seeds"
    )
    path = write_csv(Path(args.out) / "credit_spread.csv", spread, header)
    print(f"wrote {path}")


if __name__ == "__main__":
    raise SystemExit(main())
