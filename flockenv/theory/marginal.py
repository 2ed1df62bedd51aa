"""Theory of marginal speed control, paper eq. (11) and the marginal mean-speed law.

Marginal control is the potential ``V(v) = (lam / v0^6) (v.v - v0^2)^4`` (eq. 11), i.e. the
Methods force ``F_sc = (8 lam / v0^6) v (v0^2 - |v|^2)^3``. Its curvature at ``|v| = v0``
vanishes for every ``lam``. Under the paper's approximations the group mean speed ``s`` has
(unnumbered equation after eq. 11)

    P(s) = s^2 exp[-N lam (v0^2 - s^2)^4 / (T v0^6)] / Z,        s >= 0,

with typical value ``v0`` for ``N >> T/(lam v0^2)`` and ``v0 (T / (4 N lam v0^2))^{1/8}`` for
``N << T/(lam v0^2)``.

Everything depends on the parameters only through the dimensionless number

    kappa = N lam v0^2 / T = N / N*,     N* = T / (lam v0^2)   (the crossover size),

and the reduced speed ``u = s / v0``: ``P(u) ∝ u^2 exp[-kappa (1 - u^2)^4]``. The normalisation
is computed by adaptive quadrature on a support adapted to the width of the law (it spans from
``kappa ~ 1e-8`` to ``kappa ~ 1e16`` without loss: the law is ~``(16 kappa)^{-1/4}`` wide for
large ``kappa`` and extends to ``u ~ kappa^{-1/8}`` for small ``kappa``).

Units: speeds in the units of ``v0``; ``lam`` and ``T`` in the model's energy units.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numpy.typing import ArrayLike
from scipy.integrate import quad
from scipy.optimize import brentq

from flockenv.theory.linear import (
    _check_n,
    _check_nonnegative,
    _check_positive,
    _check_scalar,
    _out,
    _speeds,
)

__all__ = [
    "marginal_crossover_size",
    "marginal_mean_speed_moments",
    "marginal_mean_speed_pdf",
    "marginal_typical_speed",
]

#: Log-density drop (in e-folds) from the peak at which the integration support is cut;
#: the neglected mass is below ``exp(-_SUPPORT_DROP)`` relative.
_SUPPORT_DROP = 60.0


def _softplus(t: float) -> float:
    """``log(1 + e^t)`` without overflow."""
    return t + math.log1p(math.exp(-t)) if t > 0.0 else math.log1p(math.exp(t))


def _log_density_u(u: float | np.ndarray, kappa: float) -> float | np.ndarray:
    """Unnormalised reduced log-density ``2 log u - kappa (1 - u^2)^4`` (``u > 0``).

    ``1 - u^2`` is formed as ``(1 - u)(1 + u)`` to keep relative accuracy near ``u = 1``.
    """
    with np.errstate(over="ignore"):
        q = ((1.0 - u) * (1.0 + u)) ** 4
        return 2.0 * np.log(u) - kappa * q


def _typical_u_exact(kappa: float) -> float:
    """Exact argmax ``u* > 1`` of ``u^2 exp[-kappa (1 - u^2)^4]``.

    ``d/du log P = 2/u + 8 kappa u (1 - u^2)^3 = 0``. For ``u < 1`` both terms are positive, so
    the maximum lies at ``u > 1`` where, with ``y = u^2`` and ``z = y - 1 > 0``, it reads
    ``z^3 (1 + z) = 1 / (4 kappa)``. The left side is increasing, so the root is unique; it is
    solved for ``t = log z``: ``h(t) = 3 t + log(1 + e^t) + log(4 kappa) = 0`` with
    ``3 <= h' <= 4``, bracketed by
    ``min(-(L + log 2)/3, -(L + log 2)/4) <= t* <= min(-L/3, -L/4)``, ``L = log(4 kappa)``.
    Limits: ``u* - 1 ~ (4 kappa)^{-1/3} / 2`` (``kappa >> 1``),
    ``u* ~ (4 kappa)^{-1/8} [1 + (3/8)(4 kappa)^{1/4}]`` (``kappa << 1``).
    """
    if math.isinf(kappa):
        return 1.0
    big_l = math.log(4.0) + math.log(kappa)

    def h(t: float) -> float:
        return 3.0 * t + _softplus(t) + big_l

    # h(t) >= 3t + L and h(t) >= 4t + L  ->  t* <= min(-L/3, -L/4);
    # h(t) <= 3t + L + max(t, 0) + log 2  ->  t* >= min(-(L+log2)/3, -(L+log2)/4).
    hi = min(-big_l / 3.0, -big_l / 4.0) + 1.0
    lo = min(-(big_l + math.log(2.0)) / 3.0, -(big_l + math.log(2.0)) / 4.0) - 1.0
    t_star = brentq(h, lo, hi, xtol=1e-15, rtol=4.0 * np.finfo(float).eps, maxiter=500)
    if t_star > 0.0:
        return math.exp(0.5 * t_star) * math.sqrt(1.0 + math.exp(-t_star))
    return math.sqrt(1.0 + math.exp(t_star))


def _typical_u_asymptotic(kappa: float) -> float:
    """Paper's two-regime formula, joined by ``max``: ``u = max(1, (4 kappa)^{-1/8})``.

    The branches cross at ``kappa = 1/4`` (``N = N*/4``); the result is continuous there.
    """
    if math.isinf(kappa):
        return 1.0
    return max(1.0, (4.0 * kappa) ** (-0.125))


@functools.lru_cache(maxsize=4096)
def _marginal_reduced(kappa: float) -> tuple[float, float, float, float]:
    """Return ``(u*, log Z_u, mean_u, std_u)`` of ``P(u) ∝ u^2 exp[-kappa (1 - u^2)^4]``.

    ``Z_u = int_0^inf u^2 exp[-kappa(1-u^2)^4] du``. The integrals run over
    ``[u_lo, u_hi]``, the points where the log-density has dropped by ``_SUPPORT_DROP`` below
    its maximum (found by root finding; the density is unimodal), split at the peak.
    """
    u_star = _typical_u_exact(kappa)
    f_star = float(_log_density_u(u_star, kappa))
    drop = _SUPPORT_DROP

    def excess(u: float) -> float:
        return float(_log_density_u(u, kappa)) - f_star + drop

    # Lower end: f(u* eps) <= 2 log u* + 2 log eps and f* >= 2 log u* - 1/4 (at the peak
    # kappa (y-1)^4 = (y-1)/(4y) < 1/4), so eps = exp(-(drop + 1)/2) is below the cut.
    u_floor = u_star * math.exp(-0.5 * (drop + 1.0))
    u_lo = brentq(excess, u_floor, u_star, xtol=1e-300, rtol=1e-12)
    # Upper end: grow the step from the quartic width until the density has dropped enough.
    step = 0.5 * (1.0 / (16.0 * kappa)) ** 0.25 + 0.1 * (u_star - 1.0)
    while excess(u_star + step) > 0.0:
        step *= 2.0
    u_hi = brentq(excess, u_star, u_star + step, xtol=1e-300, rtol=1e-12)

    def weight(u: float) -> float:
        return math.exp(float(_log_density_u(u, kappa)) - f_star)

    def integrate(fun) -> float:
        opts = {"epsabs": 0.0, "epsrel": 1e-13, "limit": 400}
        return quad(fun, u_lo, u_star, **opts)[0] + quad(fun, u_star, u_hi, **opts)[0]

    mass = integrate(weight)
    mean_u = integrate(lambda u: u * weight(u)) / mass
    var_u = integrate(lambda u: (u - mean_u) ** 2 * weight(u)) / mass
    return u_star, f_star + math.log(mass), mean_u, math.sqrt(max(var_u, 0.0))


def _kappa(n: ArrayLike, lam: ArrayLike, t: ArrayLike, v: ArrayLike) -> np.ndarray:
    """``kappa = N lam v0^2 / T`` (``inf`` where ``T = 0``), validated arrays in."""
    with np.errstate(divide="ignore"):
        return np.asarray(n * lam * v * v / t, dtype=float)


def marginal_crossover_size(lam: ArrayLike, T: ArrayLike, v0: ArrayLike) -> float | np.ndarray:
    """Crossover group size of marginal control, ``N* = T / (lam v0^2)``.

    Above ``N*`` the typical group speed is ``v0``; well below it grows as
    ``v0 (N* / (4 N))^{1/8}``.

    Args:
        lam: Marginal amplitude, ``lam > 0``.
        T: Noise strength, ``T >= 0``.
        v0: Reference speed, ``v0 > 0``.

    All arguments broadcast against each other.

    Returns:
        ``N*`` (dimensionless): a float for scalar inputs, else an array.

    Raises:
        ValueError: naming the offending argument.
    """
    lam_ = _check_positive("lam", lam)
    t = _check_nonnegative("T", T)
    v = _check_positive("v0", v0)
    return _out(t / (lam_ * v * v))


def marginal_mean_speed_pdf(
    s: ArrayLike, N: float, lam: float, T: float, v0: float
) -> float | np.ndarray:
    """Probability density of the group mean speed under marginal control.

    ``P(s) = s^2 exp[-N lam (v0^2 - s^2)^4 / (T v0^6)] / Z`` for ``s >= 0`` (``0`` for
    ``s < 0``): the unnumbered equation following paper eq. (11). ``Z`` is computed by adaptive
    quadrature (relative accuracy ~1e-12) on the support where the density is within
    ``exp(-60)`` of its peak; results are cached per ``kappa = N lam v0^2 / T``. Evaluated in
    log space: no overflow or NaN for large ``N lam / T`` or far tails.

    Args:
        s: Mean speed(s) where the density is evaluated (units of ``v0``); any shape.
        N: Number of particles, ``N >= 1`` (scalar).
        lam: Marginal amplitude ``lambda``, ``lam > 0`` (scalar).
        T: Noise strength, ``T > 0`` (scalar). ``T = 0`` has no density (delta at ``v0``) and
            raises.
        v0: Reference speed, ``v0 > 0`` (scalar).

    Returns:
        The density in units of ``1/v0``, same shape as ``s`` (a float for scalar ``s``).

    Raises:
        ValueError: naming the offending argument.
    """
    n = _check_scalar("N", _check_n(N))
    lam_ = _check_scalar("lam", _check_positive("lam", lam))
    t = _check_scalar("T", _check_positive("T", T))
    v = _check_scalar("v0", _check_positive("v0", v0))
    s_arr = _speeds(s)
    kappa = n * lam_ * v * v / t
    _, log_z_u, _, _ = _marginal_reduced(kappa)
    out = np.zeros_like(s_arr)
    pos = (s_arr > 0.0) & np.isfinite(s_arr)
    u = s_arr[pos] / v
    with np.errstate(under="ignore"):
        out[pos] = np.exp(_log_density_u(u, kappa) - log_z_u) / v
    return _out(out)


_typical_exact_vec = np.vectorize(_typical_u_exact, otypes=[float])
_typical_asym_vec = np.vectorize(_typical_u_asymptotic, otypes=[float])


def marginal_typical_speed(
    N: ArrayLike, lam: ArrayLike, T: ArrayLike, v0: ArrayLike, exact: bool = True
) -> float | np.ndarray:
    """Typical (most probable) group mean speed under marginal control.

    With ``exact=True``: the argmax of the marginal ``P(s)``, i.e. the root ``s > v0`` of
    ``d/ds log P = 2/s + 8 N lam s (v0^2 - s^2)^3 / (T v0^6) = 0``. With ``y = (s/v0)^2`` it
    is the unique root ``y > 1`` of ``(y - 1)^3 y = T / (4 N lam v0^2)``, solved numerically
    to machine precision.

    With ``exact=False``: the paper's two-regime asymptotic formula, joined by taking the
    larger branch,

        s_typical = v0 max(1, (T / (4 N lam v0^2))^{1/8}),

    so the switch is at ``N = N*/4`` with ``N* = T/(lam v0^2)``. Its relative error against the
    exact argmax is ``~ (1/2)(4 N/N*)^{-1/3}`` for ``N >> N*`` and
    ``~ (3/8)(4 N/N*)^{1/4}`` for ``N << N*`` (both vanish, slowly in the second case), and
    is largest (the formula is 26 % low) at the switch ``N = N*/4``.

    Args:
        N: Number of particles, ``N >= 1``.
        lam: Marginal amplitude, ``lam > 0``.
        T: Noise strength, ``T >= 0``; ``T = 0`` gives exactly ``v0``.
        v0: Reference speed, ``v0 > 0``.
        exact: Numerical argmax (default) or the paper's asymptotic formula.

    All numeric arguments broadcast against each other.

    Returns:
        The typical speed (units of ``v0``): a float for scalar inputs, else an array.

    Raises:
        ValueError: naming the offending argument.
    """
    n = _check_n(N)
    lam_ = _check_positive("lam", lam)
    t = _check_nonnegative("T", T)
    v = _check_positive("v0", v0)
    kappa = _kappa(n, lam_, t, v)
    u = _typical_exact_vec(kappa) if exact else _typical_asym_vec(kappa)
    return _out(v * u)


def _marginal_moments_u(kappa: float) -> tuple[float, float]:
    """(mean_u, std_u) with the degenerate ``kappa = inf`` (``T = 0``) case."""
    if math.isinf(kappa):
        return 1.0, 0.0
    _, _, mean_u, std_u = _marginal_reduced(float(kappa))
    return mean_u, std_u


_marginal_moments_vec = np.vectorize(_marginal_moments_u, otypes=[float, float])


def marginal_mean_speed_moments(
    N: ArrayLike, lam: ArrayLike, T: ArrayLike, v0: ArrayLike
) -> tuple[float | np.ndarray, float | np.ndarray]:
    """Mean and standard deviation of the group mean speed under the marginal ``P(s)``.

    Computed by adaptive quadrature in ``u = s/v0`` (relative accuracy ~1e-12), about the
    numerically found mean (no cancellation for narrow laws). For ``N >> N*`` the law is
    nearly ``exp[-16 kappa (u-1)^4]``: ``mean ~ v0``, ``std ~ 0.581 v0 (16 N/N*)^{-1/4}``
    (``0.581 = sqrt(Gamma(3/4)/Gamma(1/4))``).

    Args:
        N: Number of particles, ``N >= 1``.
        lam: Marginal amplitude, ``lam > 0``.
        T: Noise strength, ``T >= 0``; ``T = 0`` gives ``(v0, 0.0)``.
        v0: Reference speed, ``v0 > 0``.

    All arguments broadcast against each other.

    Returns:
        ``(mean, std)`` in units of ``v0``: floats for scalar inputs, else arrays.

    Raises:
        ValueError: naming the offending argument.
    """
    n = _check_n(N)
    lam_ = _check_positive("lam", lam)
    t = _check_nonnegative("T", T)
    v = _check_positive("v0", v0)
    kappa = _kappa(n, lam_, t, v)
    mean_u, std_u = _marginal_moments_vec(kappa)
    return _out(v * mean_u), _out(v * std_u)
