r"""Reward terms of the flock environment: pure, vectorised functions of the state.

The reward of bird ``i`` after an env step is

.. math::

    r_i = \underbrace{w_\mathrm{corr}\,\frac{\xi}{L}
          - w_\mathrm{drift}\left(\frac{s - \bar v_0}{\bar v_0}\right)^2}_{\text{team reward}}
          - w_\mathrm{ind}\left(\frac{|\mathbf v_i| - v_{0,i}}{v_{0,i}}\right)^2

with ``s = (1/N) sum_i |v_i|`` the group mean speed at this step, ``v0_bar`` the
flock's mean reference speed (``v0`` for a homogeneous flock), ``xi`` the
eq. (17) correlation length of the speed fluctuations (refreshed every
``corr_every`` steps) and ``L`` the longest box side. All terms are
dimensionless.

Why these terms (the paper's two experimental traits):

* ``xi / L``: scale-free speed correlations mean ``xi`` grows with ``L``
  (``xi ~ L/9`` in starling flocks); a bounded correlation length gives
  ``xi / L -> 0`` in large flocks. Stiff linear control (``g = 1``) loses here.
* the drift penalty is charged at every step, so its episode mean is
  ``<(s_t - v0)^2> / v0^2 = (<s> - v0)^2 / v0^2 + Var(s) / v0^2``: it charges both the
  entropic drift of the mean speed (eq. 7) and the width of ``P(s)`` (eq. 6), both of
  which blow up in small flocks under weak linear control (``g = 1e-3``). A
  squared-mean penalty ``(<s> - v0)^2`` cannot separate marginal from linear
  control (reference NOTES).

Difference credit (``credit="difference"``, Wolpert & Tumer): the team reward ``G``
moves by ``O(1/N)`` when one bird changes its speed, so under ``credit="team"`` a
shared policy's gradient is buried in the other birds' noise. The difference reward
``D_i = G(z) - G(z_-i)`` compares ``G`` with ``G`` of the counterfactual flock
``z_-i``; it has the same dependence on bird ``i``'s own state as ``G`` (factored)
and little of the others'. Bird ``i`` receives ``N D_i``: ``D_i`` is ``O(1/N)``, so the
scaled reward is ``O(1)``, comparable to ``G`` (the weights and PPO settings of the
team setting carry over), and ``N dD_i/d|v_i| = N dG/d|v_i|``. The counterfactual is
**removal**: the flock without bird ``i``, the others keeping their positions and
velocities (same box, same ``L``):

* drift: ``s_-i = (N s - |v_i|) / (N - 1)``, and the reference speed is the mean over
  the others, ``v0_-i = (N v0_bar - v0_i) / (N - 1)`` (equal to ``v0`` unless
  ``v0_spread > 0``); ``N D_i^drift = -N w_drift [d(s, v0_bar) - d(s_-i, v0_-i)]``
  with ``d`` the drift penalty. Charged at every step.
* correlation: ``xi'_i`` of the ``N - 1`` birds, fluctuations about their own mean
  speed (:mod:`flockenv.observables.leave_one_out`, exact, one pair pass), bins with
  fewer than ``ceil(corr_min_pairs (N - 1))`` ordered pairs dropped (the env's rule for
  ``N - 1`` birds); ``N D_i^corr = N w_corr (xi - xi'_i) / L``. Refreshed with ``xi``
  (every ``corr_every`` steps) and held in between, like ``xi`` itself. ``xi`` is
  piecewise smooth in the velocities: ``D_i^corr`` jumps where a bin crosses the
  pair threshold or the first valid ``C`` sample changes sign (see that module).

Impulse credit (``credit="impulse"``): the correlation part as above; the drift part
against the flock without bird ``i``'s *control impulse* ``J_i = sum_t f_i h`` (group
speed ``s - J_i / N``), because alignment conserves ``sum_j v_j`` and hands a bird's
speed change to the flock within a fraction of a time unit, after which the removal
counterfactual no longer sees it (:func:`impulse_drift_credit`). First order in the
forces; a bird that has not acted gets a drift part of exactly zero.

The unstable-step penalty and the individual term are not differences: every bird
of an unstable step is charged ``unstable_penalty``, and ``w_ind`` acts per bird as
under team credit.
"""

from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from flockenv.env.config import FlockEnvConfig


def _power(d, power: int):
    # |d|^p for the two allowed powers (the config checks p in (1, 2)); d * d, not
    # d ** 2, keeps the rounding the rewards have always had.
    return d * d if power == 2 else abs(d)


def drift_penalty(s: float, v0: float, power: int = 2) -> float:
    r"""Group-speed penalty :math:`|(s - v_0)/v_0|^p` (dimensionless), ``p = power``.

    Args:
        s: group mean speed (length/time), or its moving average (``drift_tau > 0``).
        v0: reference speed (length/time), > 0.
        power: ``2`` (``flock_v0``) or ``1`` (``flock_v1``: proportional to the drift).

    Example:
        >>> drift_penalty(1.1, 1.0)  # doctest: +ELLIPSIS
        0.0100...
        >>> drift_penalty(0.9, 1.0, power=1)  # doctest: +ELLIPSIS
        0.0999...
    """
    d = (s - v0) / v0
    return float(_power(d, power))


def correlation_term(xi: float, length: float) -> float:
    """``xi / L`` (dimensionless); 0 when ``xi`` is undefined (no fluctuations yet)."""
    if not np.isfinite(xi):
        return 0.0
    return float(xi) / float(length)


@functools.lru_cache(maxsize=64)
def _reference_xi(box: tuple[float, float, float], dr: float) -> float:
    from flockenv.theory import massless_correlation_length

    return float(massless_correlation_length(box, dr=dr))


def reference_xi(box: np.ndarray, dr: float, min_pairs_frac: float = 0.1) -> float:
    """The massless reference ``xi_ref`` of a box (length): ``corr_norm="reference"``.

    Eq. (17) on the expected ``C(r)`` of the Gaussian speed-fluctuation field of the
    box's cubic lattice without speed control (:func:`flockenv.theory.massless_correlation_length`,
    bins ``dr``). It depends on the box and the bins only (not on ``T``, ``J`` or
    ``v0``), so it is computed once per box and cached. ``min_pairs_frac`` is accepted
    for symmetry with the measured ``xi``; on the lattice every non-empty bin holds at
    least ``N`` ordered pairs, so the env's rule drops none of them.
    """
    del min_pairs_frac
    return _reference_xi(tuple(float(x) for x in np.asarray(box).reshape(3)), float(dr))


def reward_formula(config: FlockEnvConfig) -> str:
    """The team reward of a configuration as one line of text (reports, logs).

    Example:
        >>> from flockenv.env.config import FlockEnvConfig
        >>> reward_formula(FlockEnvConfig())
        '1 * xi/L - 3 * ((s - v0)/v0)^2'
    """
    corr = "xi/L" if config.corr_norm == "L" else "xi/xi_ref"
    speed = "s" if config.drift_tau == 0 else f"s_avg[{config.drift_tau:g}]"
    dev = f"(({speed} - v0)/v0)^2" if config.drift_power == 2 else f"|({speed} - v0)/v0|"
    text = f"{config.w_corr:g} * {corr} - {config.w_drift:g} * {dev}"
    if config.w_ind:
        text += f" - {config.w_ind:g} * ((v_i - v0_i)/v0_i)^2"
    return text


def individual_penalty(speed: np.ndarray, v0: np.ndarray) -> np.ndarray:
    r"""Per-bird speed penalty :math:`((|v_i| - v_{0,i}) / v_{0,i})^2`, shape ``(N,)``."""
    d = (speed - v0) / v0
    return d * d


def team_reward(xi_over_l: float, drift: float, w_corr: float, w_drift: float) -> float:
    r"""Shared reward :math:`w_\mathrm{corr}\,\xi/L - w_\mathrm{drift}\,\mathrm{drift}`."""
    return float(w_corr * xi_over_l - w_drift * drift)


def min_pairs_rule(min_pairs_frac: float, n: int) -> int:
    """The env's pair threshold of ``C(r)`` bins for ``n`` birds: ``max(1, ceil(frac n))``."""
    return max(1, math.ceil(min_pairs_frac * n))


class CorrelationCredit(NamedTuple):
    """``xi`` of the flock and of the flock without each bird (env conventions).

    Attributes:
        xi: eq. (17) correlation length (length; 0 when undefined, as the env holds it).
        xi_lower_bound: ``C`` never reached zero (``xi`` is a lower bound).
        xi_loo: ``(N,)`` ``xi`` without bird ``i`` (length; 0 when undefined).
    """

    xi: float
    xi_lower_bound: bool
    xi_loo: np.ndarray


def correlation_credit(
    pos: np.ndarray, vel: np.ndarray, box: np.ndarray, dr: float, min_pairs_frac: float
) -> CorrelationCredit:
    """Exact ``xi`` and leave-one-out ``xi'_i`` with the env's pair-threshold rule.

    Args:
        pos: ``(N, 3)`` positions (length).
        vel: ``(N, 3)`` velocities (length/time).
        box: ``(3,)`` box sides (length).
        dr: ``C(r)`` bin width (length).
        min_pairs_frac: ``corr_min_pairs``: thresholds ``ceil(frac N)`` for the flock and
            ``ceil(frac (N - 1))`` for each counterfactual flock.
    """
    from flockenv.observables.leave_one_out import leave_one_out_xi

    n = int(np.shape(pos)[0])
    res = leave_one_out_xi(
        pos,
        vel,
        box,
        dr,
        min_pairs_rule(min_pairs_frac, n),
        min_pairs_rule(min_pairs_frac, n - 1),
    )
    xi = float(res.xi) if math.isfinite(res.xi) else 0.0
    xi_loo = np.where(np.isfinite(res.xi_loo), res.xi_loo, 0.0)
    return CorrelationCredit(xi, bool(not math.isfinite(res.r0)), xi_loo)


def drift_credit(
    speed: np.ndarray, s: float, v0: np.ndarray, power: int = 2
) -> tuple[float, np.ndarray]:
    r"""Drift penalty of the flock and of the flock without each bird (dimensionless).

    .. math::

        s_{-i} = \frac{N s - |v_i|}{N - 1},\qquad
        \bar v_{0,-i} = \frac{N \bar v_0 - v_{0,i}}{N - 1},\qquad
        d_{-i} = \left|\frac{s_{-i} - \bar v_{0,-i}}{\bar v_{0,-i}}\right|^p

    Args:
        speed: ``(N,)`` speeds ``|v_i|`` (length/time).
        s: their mean (length/time; the env's rounding).
        v0: ``(N,)`` reference speeds ``v0_i`` (length/time).
        power: ``p`` of :func:`drift_penalty`. With moving averages (``drift_tau > 0``),
            ``speed`` and ``s`` are the per-bird and group averages: the average of
            ``s_-i`` is ``(N s_avg - |v_i|_avg) / (N - 1)`` exactly (averaging is linear).

    Returns:
        ``(d, d_loo (N,))`` with ``d = |(s - v0_bar)/v0_bar|^p``.
    """
    n = speed.shape[0]
    v0_bar = float(v0.mean())
    s_loo = (n * s - speed) / (n - 1)
    v0_loo = (n * v0_bar - v0) / (n - 1)
    d = (s_loo - v0_loo) / v0_loo
    return drift_penalty(s, v0_bar, power), _power(d, power)


def impulse_drift_credit(
    s: float, impulse: np.ndarray, v0_bar: float, power: int = 2
) -> np.ndarray:
    r"""Drift penalty of the flock without each bird's control impulse (dimensionless).

    ``credit="impulse"``'s counterfactual for the drift term: the same flock, with the
    speed bird ``i``'s own force has put into it since the reset taken out,

    .. math::

        J_i = \sum_t f_i(t)\,h,\qquad s_{-i} = s - \frac{J_i}{N},\qquad
        d_{-i} = \left|\frac{s_{-i} - \bar v_0}{\bar v_0}\right|^p

    (``h = substeps * dt`` the env step, ``f_i`` the applied scalar force along
    ``v_hat_i``, so it changes ``|v_i|`` by ``f_i h`` to first order). Why not removal:
    the alignment term ``-J sum_j n_ij (v_i - v_j)`` conserves ``sum_j v_j``, so a
    speed kick leaves the bird that made it within a fraction of a time unit and stays
    in the group speed (measured on ``flock_v1`` flocks under marginal control: 5 % of
    ``v0`` given to one bird for one decision is 0.34 of it left in that bird's own
    offset ``|v_i| - s`` one decision later, 0.02 after 1 time unit, while ``N (s - s')``
    keeps 0.93 of it after 1 time unit and 0.35 after 30). The removal
    counterfactual, a function of the current state, sees only the first part. The
    impulse counterfactual charges bird ``i`` for all of it, as long as the flock
    keeps it (the other birds' restoring forces enter their own ``J_j``). It is first
    order in the forces: it neglects the change of the others' forces and of the
    thermal part of ``s`` that the kick itself causes. With ``drift_tau > 0``, ``s``
    and ``J_i`` are the moving averages (averaging is linear, so ``s_avg - J_avg/N``
    is the average of ``s_-i``).

    Args:
        s: group mean speed, or its moving average (length/time).
        impulse: ``(N,)`` ``J_i``, or their moving averages (length/time).
        v0_bar: the flock's mean reference speed (length/time).
        power: ``p`` of :func:`drift_penalty`.

    Returns:
        ``(N,)`` ``d_-i``; bird ``i``'s drift part of the reward is
        ``-N w_drift (d - d_-i)`` (:func:`difference_terms`), zero for a bird that has
        not acted.
    """
    n = impulse.shape[0]
    return _power((s - impulse / n - v0_bar) / v0_bar, power)


def difference_terms(
    n: int,
    xi_over_l: float,
    xi_loo_over_l: np.ndarray,
    drift: float,
    drift_loo: np.ndarray,
    w_corr: float,
    w_drift: float,
) -> tuple[np.ndarray, np.ndarray]:
    r"""Scaled difference rewards ``N D_i`` split into their two terms.

    ``N D_i^corr = N w_corr (xi - xi'_i)/L`` and
    ``N D_i^drift = -N w_drift (d - d_-i)`` (dimensionless).

    Returns:
        ``(corr (N,), drift (N,))``; the reward is their sum.
    """
    corr = n * w_corr * (xi_over_l - xi_loo_over_l)
    drift_part = -n * w_drift * (drift - drift_loo)
    return corr, drift_part


class DifferenceReward(NamedTuple):
    """The team reward and the scaled difference rewards of one state.

    Attributes:
        team: ``G`` (dimensionless).
        reward: ``(N,)`` ``N D_i = N [G(z) - G(z_-i)]``.
        corr: ``(N,)`` its correlation part.
        drift: ``(N,)`` its drift part.
        team_loo: ``(N,)`` ``G(z_-i)``.
    """

    team: float
    reward: np.ndarray
    corr: np.ndarray
    drift: np.ndarray
    team_loo: np.ndarray


def correlation_norm(box: np.ndarray, config: FlockEnvConfig) -> float:
    """What ``xi`` is divided by: ``L`` (``corr_norm="L"``) or ``xi_ref`` of the box."""
    if config.corr_norm == "L":
        return float(np.max(box))
    return reference_xi(box, config.corr_dr, config.corr_min_pairs)


def difference_reward(
    pos: np.ndarray,
    vel: np.ndarray,
    v0: np.ndarray,
    config: FlockEnvConfig,
    drift_speed: np.ndarray | None = None,
) -> DifferenceReward:
    """``G`` and ``N D_i`` of a state, as a pure function (fresh ``xi``, no holding).

    The env computes the same terms (``xi`` held between refreshes).

    Args:
        pos: ``(N, 3)`` positions (length).
        vel: ``(N, 3)`` velocities (length/time).
        v0: ``(N,)`` reference speeds (length/time).
        config: the env's :class:`~flockenv.env.config.FlockEnvConfig` (box, weights,
            ``corr_dr``, ``corr_min_pairs``, ``corr_norm``).
        drift_speed: ``(N,)`` the speeds the drift penalty is charged on: the env's
            per-bird moving averages when ``drift_tau > 0`` (they carry the history, which
            a state does not); ``None``: ``|v_i|`` of this state.
    """
    box = config.sim_config().box_array
    norm = correlation_norm(box, config)
    vel = np.asarray(vel, dtype=np.float64)
    v0 = np.asarray(v0, dtype=np.float64)
    n = vel.shape[0]
    speed = np.sqrt(np.einsum("ij,ij->i", vel, vel))
    if drift_speed is not None:
        speed = np.asarray(drift_speed, dtype=np.float64)
    cc = correlation_credit(pos, vel, box, config.corr_dr, config.corr_min_pairs)
    drift, drift_loo = drift_credit(speed, float(speed.mean()), v0, config.drift_power)
    xi_l = correlation_term(cc.xi, norm)
    team = team_reward(xi_l, drift, config.w_corr, config.w_drift)
    corr, drift_part = difference_terms(
        n, xi_l, cc.xi_loo / norm, drift, drift_loo, config.w_corr, config.w_drift
    )
    team_loo = config.w_corr * cc.xi_loo / norm - config.w_drift * drift_loo
    return DifferenceReward(team, corr + drift_part, corr, drift_part, team_loo)
