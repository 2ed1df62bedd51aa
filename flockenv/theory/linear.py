"""Theory of linear (harmonic) speed control, paper eqs. (4)-(10).

Linear control is the potential ``V(v) = g (|v| - v0)^2`` (eq. 4), i.e. the Methods force
``F_sc = 2 g v_hat (v0 - |v|)``. Under the fixed-network approximation of the paper the mean speed
of the group, ``s = (1/N) sum_i |v_i|``, has in ``d = 3`` the law (eq. 6)

    P(s) = s^2 exp[-(N g / T) (s - v0)^2] / Z,        s >= 0,

whose maximum is the typical group speed of eq. (7). The bulk speed correlation length is eq. (5)
and the "tuning window" for a size-dependent stiffness is eq. (10).

Units: speeds in the units of ``v0``; ``g``, ``J`` and ``T`` in the same energy-per-velocity-squared
units as the model's cost function (``T`` is the noise strength, per-component noise variance
``2 T dt``); lengths in the units of ``r1``.

The small validators at the top of this module are shared with :mod:`flockenv.theory.marginal`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike
from scipy.special import ndtr

__all__ = [
    "linear_bulk_correlation_length",
    "linear_control_window",
    "linear_mean_speed_moments",
    "linear_mean_speed_pdf",
    "linear_typical_speed",
    "linear_window_is_open",
    "linear_window_min_size",
]

_SQRT_2PI = math.sqrt(2.0 * math.pi)


# --------------------------------------------------------------------------------------------
# Input validation and output shaping (shared with marginal.py)
# --------------------------------------------------------------------------------------------


def _param(name: str, value: ArrayLike, *, minimum: float, strict: bool) -> np.ndarray:
    """Return ``value`` as a float array after checking it is finite and above ``minimum``.

    Raises:
        ValueError: naming ``name`` when a value is not a finite real number, or is below
            (``strict=False``) / not above (``strict=True``) ``minimum``.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a real number, got {value!r}") from exc
    if arr.size == 0:
        raise ValueError(f"{name} must not be empty")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    bad = arr <= minimum if strict else arr < minimum
    if np.any(bad):
        rel = ">" if strict else ">="
        worst = float(arr[bad].flat[0])
        raise ValueError(f"{name} must be {rel} {minimum:g}, got {worst!r}")
    return arr


def _check_n(N: ArrayLike) -> np.ndarray:
    """Validate the group size ``N >= 1`` (real values allowed: the laws are smooth in N)."""
    return _param("N", N, minimum=1.0, strict=False)


def _check_positive(name: str, value: ArrayLike) -> np.ndarray:
    """Validate ``value > 0``."""
    return _param(name, value, minimum=0.0, strict=True)


def _check_nonnegative(name: str, value: ArrayLike) -> np.ndarray:
    """Validate ``value >= 0``."""
    return _param(name, value, minimum=0.0, strict=False)


def _check_scalar(name: str, arr: np.ndarray) -> float:
    """Return the single value of a 0-d/size-1 array, else raise naming ``name``."""
    if arr.size != 1:
        raise ValueError(f"{name} must be a scalar here, got shape {arr.shape}")
    return float(arr.reshape(()))


def _out(value: np.ndarray) -> float | np.ndarray:
    """Return a Python float for 0-d results and the array otherwise."""
    value = np.asarray(value)
    return float(value) if value.ndim == 0 else value


def _out_bool(value: np.ndarray) -> bool | np.ndarray:
    """Return a Python bool for 0-d results and the array otherwise."""
    value = np.asarray(value)
    return bool(value) if value.ndim == 0 else value


def _speeds(s: ArrayLike) -> np.ndarray:
    """Validate the evaluation points of a speed density (real, not NaN; +-inf allowed)."""
    try:
        arr = np.asarray(s, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"s must be real numbers, got {s!r}") from exc
    if np.any(np.isnan(arr)):
        raise ValueError("s must not contain NaN")
    return arr


# --------------------------------------------------------------------------------------------
# Mean-speed law, eqs. (6)-(7)
# --------------------------------------------------------------------------------------------


def _gauss_tail_integrals(c: float) -> tuple[float, float, float, float, float]:
    """Return ``I_j = int_{-c}^{inf} x^j exp(-x^2/2) dx`` for ``j = 0..4`` (``c > 0``).

    Recurrence: ``I_j = (j-1) I_{j-2} + (-c)^{j-1} exp(-c^2/2)``, ``I_0 = sqrt(2 pi) Phi(c)``.
    All terms are O(1) or smaller, so nothing overflows for any ``c``; ``exp(-c^2/2)``
    underflowing to 0 at large ``c`` is harmless.
    """
    i0 = _SQRT_2PI * float(ndtr(c))
    if c > 40.0:  # exp(-c^2/2) < 1e-347 underflows: the tail is a full Gaussian
        return i0, 0.0, i0, 0.0, 3.0 * i0
    e = math.exp(-0.5 * c * c)
    i1 = e
    i2 = i0 - c * e
    i3 = 2.0 * i1 + c * c * e
    i4 = 3.0 * i2 - c**3 * e
    return i0, i1, i2, i3, i4


def _linear_reduced(alpha: float) -> tuple[float, float, float, float]:
    """Reduced moments of eq. (6) in ``x = (s - v0)/sigma``, ``sigma = v0 / sqrt(2 alpha)``.

    Here ``alpha = N g v0^2 / T`` and ``c = v0 / sigma = sqrt(2 alpha)``. With the weight
    ``w(x) = (c + x)^2 exp(-x^2/2)`` on ``x > -c`` (that is ``s^2 exp[-(Ng/T)(s-v0)^2]``
    up to ``sigma^2``), return ``(c, log D0, E[x], Var[x])`` where ``D0 = int w``.
    Moments are taken about ``v0`` so the variance has no cancellation when the law is narrow.
    """
    c = math.sqrt(2.0 * alpha)
    i0, i1, i2, i3, i4 = _gauss_tail_integrals(c)
    if c >= 1.0:  # divide everything by c^2: no overflow for huge c
        d0 = i0 + 2.0 * i1 / c + i2 / c / c
        d1 = i1 + 2.0 * i2 / c + i3 / c / c
        d2 = i2 + 2.0 * i3 / c + i4 / c / c
        log_d0 = math.log(d0) + 2.0 * math.log(c)
    else:
        d0 = c * c * i0 + 2.0 * c * i1 + i2
        d1 = c * c * i1 + 2.0 * c * i2 + i3
        d2 = c * c * i2 + 2.0 * c * i3 + i4
        log_d0 = math.log(d0)
    mean_x = d1 / d0
    var_x = max(d2 / d0 - mean_x * mean_x, 0.0)
    return c, log_d0, mean_x, var_x


def linear_mean_speed_pdf(
    s: ArrayLike, N: float, g: float, T: float, v0: float
) -> float | np.ndarray:
    """Probability density of the group mean speed under linear control, paper eq. (6).

    ``P(s) = s^2 exp[-(N g / T)(s - v0)^2] / Z`` for ``s >= 0`` and ``0`` for ``s < 0``, with
    ``Z = int_0^inf s^2 exp[-(N g/T)(s - v0)^2] ds`` in closed form: with
    ``sigma = sqrt(T / (2 N g))`` and ``c = v0 / sigma``,
    ``Z = sigma^3 [c^2 I_0 + 2 c I_1 + I_2]``, ``I_j = int_{-c}^inf x^j e^{-x^2/2} dx``
    (``I_0 = sqrt(2 pi) Phi(c)``, ``I_1 = e^{-c^2/2}``, ``I_2 = I_0 - c e^{-c^2/2}``).
    Evaluated in log space, so it neither overflows nor underflows to NaN for large ``N g / T``.

    Args:
        s: Mean speed(s) where the density is evaluated (same units as ``v0``); any shape.
        N: Number of particles, ``N >= 1`` (scalar).
        g: Linear stiffness, ``g > 0`` (scalar).
        T: Noise strength (temperature), ``T > 0`` (scalar). ``T = 0`` has no density (the law
            is a delta at ``v0``) and raises.
        v0: Reference speed, ``v0 > 0`` (scalar).

    Returns:
        The density in units of ``1/v0``, same shape as ``s`` (a float for scalar ``s``).

    Raises:
        ValueError: naming the offending argument.
    """
    n = _check_scalar("N", _check_n(N))
    g_ = _check_scalar("g", _check_positive("g", g))
    t = _check_scalar("T", _check_positive("T", T))
    v = _check_scalar("v0", _check_positive("v0", v0))
    s_arr = _speeds(s)
    a = n * g_ / t
    alpha = a * v * v
    c, log_d0, _, _ = _linear_reduced(alpha)
    sigma = v / c
    log_z = 3.0 * math.log(sigma) + log_d0
    out = np.zeros_like(s_arr)
    pos = (s_arr > 0.0) & np.isfinite(s_arr)
    sp = s_arr[pos]
    with np.errstate(under="ignore", over="ignore"):
        out[pos] = np.exp(2.0 * np.log(sp) - a * (sp - v) ** 2 - log_z)
    return _out(out)


def linear_typical_speed(
    N: ArrayLike, g: ArrayLike, T: ArrayLike, v0: ArrayLike
) -> float | np.ndarray:
    """Typical (most probable) group mean speed under linear control, paper eq. (7).

    ``s_typical = (v0 / 2) (1 + sqrt(1 + 4 T / (N g v0^2)))``: the exact argmax of eq. (6)
    (root of ``2/s = 2 (N g / T)(s - v0)``). Tends to ``v0`` as ``N -> inf``; grows as
    ``sqrt(T / (N g))`` for ``N g v0^2 << T``.

    Args:
        N: Number of particles, ``N >= 1``.
        g: Linear stiffness, ``g > 0``.
        T: Noise strength, ``T >= 0``; ``T = 0`` gives exactly ``v0``.
        v0: Reference speed, ``v0 > 0``.

    All arguments broadcast against each other.

    Returns:
        The typical speed (units of ``v0``): a float for scalar inputs, else an array.

    Raises:
        ValueError: naming the offending argument.
    """
    n = _check_n(N)
    g_ = _check_positive("g", g)
    t = _check_nonnegative("T", T)
    v = _check_positive("v0", v0)
    x = 4.0 * t / (n * g_ * v * v)
    return _out(0.5 * v * (1.0 + np.sqrt(1.0 + x)))


def _linear_moments_scalar(n: float, g: float, t: float, v: float) -> tuple[float, float]:
    """(mean, std) of eq. (6) for scalar, validated parameters."""
    if t == 0.0:
        return v, 0.0
    alpha = n * g * v * v / t
    c, _, mean_x, var_x = _linear_reduced(alpha)
    sigma = v / c
    return v + sigma * mean_x, sigma * math.sqrt(var_x)


_linear_moments_vec = np.vectorize(_linear_moments_scalar, otypes=[float, float])


def linear_mean_speed_moments(
    N: ArrayLike, g: ArrayLike, T: ArrayLike, v0: ArrayLike
) -> tuple[float | np.ndarray, float | np.ndarray]:
    """Mean and standard deviation of the group mean speed ``s`` under eq. (6), closed form.

    With ``sigma = sqrt(T / (2 N g))``, ``c = v0 / sigma`` and ``x = (s - v0) / sigma``, the law
    is ``(c + x)^2 exp(-x^2/2)`` on ``x > -c``; its moments follow from the Gaussian tail
    integrals ``I_j`` (``I_j = (j-1) I_{j-2} + (-c)^{j-1} e^{-c^2/2}``):
    ``E[x] = D1/D0``, ``E[x^2] = D2/D0`` with ``D_k = c^2 I_k + 2 c I_{k+1} + I_{k+2}``, and
    ``mean = v0 + sigma E[x]``, ``std = sigma sqrt(E[x^2] - E[x]^2)``.
    For ``N g v0^2 >> T``: ``mean ~ v0 + T/(N g v0)``, ``std ~ sqrt(T/(2 N g))``.

    These are what a time average of the simulated group speed (mean and spread of ``s_t``)
    should reproduce where eq. (6) holds.

    Args:
        N: Number of particles, ``N >= 1``.
        g: Linear stiffness, ``g > 0``.
        T: Noise strength, ``T >= 0``; ``T = 0`` gives ``(v0, 0.0)``.
        v0: Reference speed, ``v0 > 0``.

    All arguments broadcast against each other.

    Returns:
        ``(mean, std)`` in units of ``v0``: floats for scalar inputs, else arrays.

    Raises:
        ValueError: naming the offending argument.
    """
    n = _check_n(N)
    g_ = _check_positive("g", g)
    t = _check_nonnegative("T", T)
    v = _check_positive("v0", v0)
    mean, std = _linear_moments_vec(n, g_, t, v)
    return _out(mean), _out(std)


# --------------------------------------------------------------------------------------------
# Correlation length and tuning window, eqs. (5), (8)-(10)
# --------------------------------------------------------------------------------------------


def linear_bulk_correlation_length(
    r1: ArrayLike, J: ArrayLike, n_c: ArrayLike, g: ArrayLike
) -> float | np.ndarray:
    """Bulk speed correlation length under linear control, paper eq. (5).

    ``xi_sp = r1 sqrt(J n_c / g)``: the correlation length of an infinite flock; a finite flock
    of size ``L`` is scale-free (``xi ~ L``) only while ``xi_sp >> L``.

    Args:
        r1: Mean nearest-neighbour distance, ``r1 > 0`` (length unit).
        J: Alignment (imitation) strength, ``J > 0``.
        n_c: Mean number of interacting neighbours, ``n_c > 0``.
        g: Linear stiffness, ``g > 0`` (same units as ``J``).

    All arguments broadcast against each other.

    Returns:
        ``xi_sp`` in the units of ``r1``: a float for scalar inputs, else an array.

    Raises:
        ValueError: naming the offending argument.
    """
    r = _check_positive("r1", r1)
    j = _check_positive("J", J)
    nc = _check_positive("n_c", n_c)
    g_ = _check_positive("g", g)
    return _out(r * np.sqrt(j * nc / g_))


def linear_control_window(
    L: ArrayLike,
    J: ArrayLike,
    n_c: ArrayLike,
    T: ArrayLike,
    v0: ArrayLike,
    r1: ArrayLike = 1.0,
) -> tuple[float | np.ndarray, float | np.ndarray]:
    """Boundaries of the size-dependent stiffness window of linear control, paper eq. (10).

    ``b / L^3 << g(L) << a / L^2`` with ``a = r1^2 J n_c`` (from ``xi_sp >> L``, eqs. 5, 8) and
    ``b = r1^3 T / v0^2`` (from ``T / (N g v0^2) << 1`` with ``N ~ L^3 / r1^3``, eqs. 7, 9).

    The inequalities are asymptotic ("much less than"): the returned numbers are the two
    *boundaries* ``(b/L^3, a/L^2)``, not a feasible interval. A stiffness close to either
    boundary already fails the corresponding requirement; see :func:`linear_window_is_open`
    for a check with a safety margin. ``g_low < g_high`` iff ``L > b/a``.

    Args:
        L: Linear size of the flock, ``L > 0`` (units of ``r1``); any shape.
        J: Alignment strength, ``J > 0``.
        n_c: Mean number of interacting neighbours, ``n_c > 0``.
        T: Noise strength, ``T >= 0`` (``T = 0`` gives ``g_low = 0``).
        v0: Reference speed, ``v0 > 0``.
        r1: Mean nearest-neighbour distance, ``r1 > 0`` (default 1, the lattice spacing at
            density 1).

    All arguments broadcast against each other.

    Returns:
        ``(g_low, g_high) = (b / L^3, a / L^2)``: floats for scalar inputs, else arrays.

    Raises:
        ValueError: naming the offending argument.
    """
    ell = _check_positive("L", L)
    j = _check_positive("J", J)
    nc = _check_positive("n_c", n_c)
    t = _check_nonnegative("T", T)
    v = _check_positive("v0", v0)
    r = _check_positive("r1", r1)
    a = r * r * j * nc
    b = r**3 * t / (v * v)
    return _out(b / ell**3), _out(a / ell**2)


def linear_window_is_open(
    L: ArrayLike,
    J: ArrayLike,
    n_c: ArrayLike,
    T: ArrayLike,
    v0: ArrayLike,
    r1: ArrayLike = 1.0,
    margin: float = 10.0,
) -> bool | np.ndarray:
    """Whether some stiffness satisfies both inequalities of eq. (10) with a safety margin.

    "``x << y``" is read as ``margin * x <= y``: a ``g`` with ``margin * b/L^3 <= g`` and
    ``margin * g <= a/L^2`` exists iff ``g_high / g_low = a L / b >= margin^2``.

    Args:
        L: Linear size of the flock, ``L > 0``; any shape.
        J: Alignment strength, ``J > 0``.
        n_c: Mean number of interacting neighbours, ``n_c > 0``.
        T: Noise strength, ``T >= 0`` (``T = 0``: always open).
        v0: Reference speed, ``v0 > 0``.
        r1: Mean nearest-neighbour distance, ``r1 > 0``.
        margin: Factor standing for "much less than", ``margin >= 1``.

    Returns:
        A bool for scalar inputs, else a boolean array.

    Raises:
        ValueError: naming the offending argument.
    """
    m = _check_scalar("margin", _param("margin", margin, minimum=1.0, strict=False))
    g_low, g_high = linear_control_window(L, J, n_c, T, v0, r1)
    return _out_bool(np.asarray(g_high) >= m * m * np.asarray(g_low))


def linear_window_min_size(
    J: ArrayLike,
    n_c: ArrayLike,
    T: ArrayLike,
    v0: ArrayLike,
    r1: ArrayLike = 1.0,
    margin: float = 10.0,
) -> float | np.ndarray:
    """Smallest flock size for which the window of eq. (10) is open with ``margin``.

    ``L_min = margin^2 b / a = margin^2 r1 T / (v0^2 J n_c)``; with ``margin = 1`` it is the
    size where the two boundaries of eq. (10) cross (the tip of the wedge in the (g, L) plane).

    Args:
        J: Alignment strength, ``J > 0``.
        n_c: Mean number of interacting neighbours, ``n_c > 0``.
        T: Noise strength, ``T >= 0``.
        v0: Reference speed, ``v0 > 0``.
        r1: Mean nearest-neighbour distance, ``r1 > 0``.
        margin: Factor standing for "much less than", ``margin >= 1``.

    Returns:
        ``L_min`` in units of ``r1``: a float for scalar inputs, else an array.

    Raises:
        ValueError: naming the offending argument.
    """
    j = _check_positive("J", J)
    nc = _check_positive("n_c", n_c)
    t = _check_nonnegative("T", T)
    v = _check_positive("v0", v0)
    r = _check_positive("r1", r1)
    m = _check_scalar("margin", _param("margin", margin, minimum=1.0, strict=False))
    return _out(m * m * r * t / (v * v * j * nc))
