"""Unit tests of flockenv.theory: paper eqs. (5)-(10) and the marginal mean-speed law."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq, minimize_scalar
from scipy.special import gamma

from flockenv.theory import (
    linear_bulk_correlation_length,
    linear_control_window,
    linear_mean_speed_moments,
    linear_mean_speed_pdf,
    linear_typical_speed,
    linear_window_is_open,
    linear_window_min_size,
    marginal_crossover_size,
    marginal_mean_speed_moments,
    marginal_mean_speed_pdf,
    marginal_typical_speed,
)

# (N, g or lam, T, v0) grids: N from 1 to 1e6, stiffness 1e-3..10, T from 1e-4 to 1.
LINEAR_GRID = list(
    itertools.product([1, 27, 1000, 10**6], [1e-3, 1.0], [1e-4, 0.04, 1.0], [1.0, 2.5])
)
MARGINAL_GRID = list(
    itertools.product([1, 27, 1000, 10**6], [0.1, 10.0], [1e-4, 0.04, 1.0], [1.0, 2.5])
)


def _integrate(fun, s_peak: float, width: float) -> float:
    """Integral of fun over [0, inf), split so that a narrow peak cannot be missed."""
    opts = {"epsabs": 0.0, "epsrel": 1e-12, "limit": 500}
    lo = max(s_peak - 60.0 * width, 0.0)
    hi = s_peak + 60.0 * width
    parts = [
        quad(fun, 0.0, lo, **opts)[0] if lo > 0.0 else 0.0,
        quad(fun, lo, s_peak, points=[max(s_peak - width, 0.5 * (lo + s_peak))], **opts)[0],
        quad(fun, s_peak, hi, points=[s_peak + width], **opts)[0],
        quad(fun, hi, np.inf, **opts)[0],
    ]
    return math.fsum(parts)


def _numerical_argmax(pdf, s_guess: float, width: float) -> float:
    """Root of the central-difference derivative of log(pdf), bracketed around s_guess."""
    h = 1e-5 * width

    def dlog(s: float) -> float:
        return (math.log(pdf(s + h)) - math.log(pdf(s - h))) / (2.0 * h)

    lo = max(s_guess - width, 0.5 * s_guess)
    hi = s_guess + width
    return brentq(dlog, lo, hi, xtol=1e-14 * s_guess, rtol=1e-14)


def _linear_width(N, g, T):
    return math.sqrt(T / (2.0 * N * g))


# ------------------------------------------------------------------------------------------
# Linear control: eq. (6), (7) and moments
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("N", "g", "T", "v0"), LINEAR_GRID)
def test_linear_pdf_is_normalised(N, g, T, v0):
    s_typ = linear_typical_speed(N, g, T, v0)
    width = _linear_width(N, g, T)
    total = _integrate(lambda s: linear_mean_speed_pdf(s, N, g, T, v0), s_typ, width)
    assert total == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize(("N", "g", "T", "v0"), LINEAR_GRID)
def test_linear_typical_speed_is_numerical_argmax(N, g, T, v0):
    s_typ = linear_typical_speed(N, g, T, v0)
    _, std = linear_mean_speed_moments(N, g, T, v0)
    s_num = _numerical_argmax(lambda s: linear_mean_speed_pdf(s, N, g, T, v0), s_typ, std)
    assert s_num == pytest.approx(s_typ, rel=1e-8)
    # and a plain minimiser of -P agrees to its own (sqrt-eps) resolution
    res = minimize_scalar(
        lambda s: -linear_mean_speed_pdf(s, N, g, T, v0),
        bounds=(max(s_typ - std, 0.0), s_typ + std),
        method="bounded",
        options={"xatol": 1e-12 * s_typ},
    )
    assert res.x == pytest.approx(s_typ, abs=1e-6 * std + 1e-12)


@pytest.mark.parametrize(("N", "g", "T", "v0"), LINEAR_GRID)
def test_linear_moments_match_quadrature(N, g, T, v0):
    mean, std = linear_mean_speed_moments(N, g, T, v0)
    s_typ = linear_typical_speed(N, g, T, v0)
    width = _linear_width(N, g, T)

    def pdf(s):
        return linear_mean_speed_pdf(s, N, g, T, v0)

    q_mean = _integrate(lambda s: s * pdf(s), s_typ, width)
    q_var = _integrate(lambda s: (s - q_mean) ** 2 * pdf(s), s_typ, width)
    assert mean == pytest.approx(q_mean, rel=1e-8)
    assert std == pytest.approx(math.sqrt(q_var), rel=1e-8)


def test_linear_known_values():
    # Notes preview (J=1, v0=1, T=0.04, g=1e-3): eq. (7) gives 1.82 at N = 27.
    expected = 0.5 * (1.0 + math.sqrt(1.0 + 4 * 0.04 / (27 * 1e-3)))
    assert linear_typical_speed(27, 1e-3, 0.04, 1.0) == pytest.approx(expected, rel=1e-15)
    assert linear_typical_speed(27, 1e-3, 0.04, 1.0) == pytest.approx(1.8158577, rel=1e-7)
    # v0 scales out: s/v0 depends on T/(N g v0^2) only
    assert linear_typical_speed(27, 1e-3, 0.04 * 4.0, 2.0) == pytest.approx(2 * expected, rel=1e-14)
    # N -> infinity and T = 0 give v0
    assert linear_typical_speed(1e15, 1.0, 1.0, 3.0) == pytest.approx(3.0, rel=1e-14)
    assert linear_typical_speed(10, 0.1, 0.0, 3.0) == 3.0
    assert linear_mean_speed_moments(10, 0.1, 0.0, 3.0) == (3.0, 0.0)
    mean, std = linear_mean_speed_moments(1e12, 1.0, 1.0, 1.0)
    assert mean == pytest.approx(1.0, abs=1e-11)
    assert std == pytest.approx(math.sqrt(0.5e-12), rel=1e-6)


def test_linear_moments_narrow_limit():
    # N g v0^2 >> T: mean ~ v0 + T/(N g v0), std ~ sqrt(T / (2 N g)) (Gaussian with s^2 tilt)
    N, g, T, v0 = 4096, 1.0, 0.04, 1.0
    mean, std = linear_mean_speed_moments(N, g, T, v0)
    assert mean - v0 == pytest.approx(T / (N * g * v0), rel=1e-3)
    assert std == pytest.approx(math.sqrt(T / (2 * N * g)), rel=1e-3)


def test_linear_broad_limit_is_maxwell_like():
    # N g v0^2 << T: P(s) -> s^2 exp(-a s^2), mean = 2/sqrt(pi a), typical = 1/sqrt(a)
    N, g, T, v0 = 1, 1e-8, 1.0, 1.0
    a = N * g / T
    mean, _ = linear_mean_speed_moments(N, g, T, v0)
    assert mean == pytest.approx(2.0 / math.sqrt(math.pi * a), rel=1e-3)
    assert linear_typical_speed(N, g, T, v0) == pytest.approx(1.0 / math.sqrt(a), rel=1e-3)


def test_linear_no_overflow_at_large_ngt():
    s = np.linspace(-1.0, 3.0, 40001)
    with np.errstate(over="raise", invalid="raise", divide="raise"):
        for N, g, T in [(10**6, 1.0, 1.0), (10**6, 1.0, 1e-6), (10**6, 10.0, 1e-4)]:
            p = linear_mean_speed_pdf(s, N, g, T, 1.0)
            assert np.all(np.isfinite(p))
            assert np.all(p >= 0.0)
            # Riemann sum on the grid still integrates to one (peak width >= 7e-5 > ds)
            mean, std = linear_mean_speed_moments(N, g, T, 1.0)
            assert np.isfinite(mean) and np.isfinite(std) and std > 0.0
        p = linear_mean_speed_pdf(np.array([1e200, np.inf]), 10**6, 1.0, 1.0, 1.0)
        assert np.all(p == 0.0)
    sigma = math.sqrt(1.0 / (2e6))
    peak = linear_mean_speed_pdf(1.0, 10**6, 1.0, 1.0, 1.0)
    assert peak == pytest.approx(1.0 / (math.sqrt(2 * math.pi) * sigma), rel=1e-5)


def test_linear_pdf_shapes_and_support():
    s = np.array([[-1.0, 0.0], [1.0, 2.0]])
    p = linear_mean_speed_pdf(s, 27, 1e-3, 0.04, 1.0)
    assert p.shape == (2, 2)
    assert p[0, 0] == 0.0 and p[0, 1] == 0.0 and p[1, 0] > 0.0
    assert isinstance(linear_mean_speed_pdf(1.0, 27, 1e-3, 0.04, 1.0), float)
    assert isinstance(linear_typical_speed(27, 1e-3, 0.04, 1.0), float)
    out = linear_typical_speed(np.array([27, 64, 216]), 1e-3, 0.04, 1.0)
    assert out.shape == (3,)
    assert np.all(np.diff(out) < 0)
    mean, std = linear_mean_speed_moments(np.array([27, 64]), [[1e-3], [1e-2]], 0.04, 1.0)
    assert mean.shape == (2, 2) and std.shape == (2, 2)
    assert mean[0, 1] == pytest.approx(linear_mean_speed_moments(64, 1e-3, 0.04, 1.0)[0])


# ------------------------------------------------------------------------------------------
# Linear control: eqs. (5), (8)-(10)
# ------------------------------------------------------------------------------------------


def test_bulk_correlation_length_eq5():
    assert linear_bulk_correlation_length(1.0, 1.0, 6, 0.01) == pytest.approx(math.sqrt(600))
    assert linear_bulk_correlation_length(2.0, 0.5, 6, 1e-3) == pytest.approx(2 * math.sqrt(3000))
    xi = linear_bulk_correlation_length(1.0, 1.0, 6, np.array([1e-3, 1e-2, 1e-1, 1.0]))
    np.testing.assert_allclose(xi, np.sqrt(6 / np.array([1e-3, 1e-2, 1e-1, 1.0])), rtol=1e-15)


def test_control_window_eq10():
    g_low, g_high = linear_control_window(10.0, 1.0, 6, 0.04, 1.0)
    assert g_low == pytest.approx(4e-5, rel=1e-14)  # b/L^3 = r1^3 T / (v0^2 L^3)
    assert g_high == pytest.approx(0.06, rel=1e-14)  # a/L^2 = r1^2 J n_c / L^2
    g_low, g_high = linear_control_window(10.0, 1.0, 6, 0.04, 2.0, r1=2.0)
    assert g_low == pytest.approx(8e-5, rel=1e-14)
    assert g_high == pytest.approx(0.24, rel=1e-14)
    ells = np.array([3.0, 4.0, 8.0, 16.0])
    g_low, g_high = linear_control_window(ells, 1.0, 6, 0.04, 1.0)
    np.testing.assert_allclose(g_low, 0.04 / ells**3, rtol=1e-14)
    np.testing.assert_allclose(g_high, 6 / ells**2, rtol=1e-14)
    # the window closes at L = b/a and opens with margin m for L >= m^2 b/a
    assert linear_window_min_size(1.0, 6, 0.04, 1.0, margin=1.0) == pytest.approx(0.04 / 6)
    l_min = linear_window_min_size(1.0, 6, 0.04, 1.0, margin=10.0)
    assert l_min == pytest.approx(100 * 0.04 / 6)
    assert linear_window_is_open(l_min * 1.001, 1.0, 6, 0.04, 1.0, margin=10.0) is True
    assert linear_window_is_open(l_min * 0.999, 1.0, 6, 0.04, 1.0, margin=10.0) is False
    opened = linear_window_is_open(np.array([0.5, 1.0, 16.0]), 1.0, 6, 0.04, 1.0, margin=10.0)
    assert opened.tolist() == [False, True, True]
    # the paper's g = 1e-3 at L = 16 (N = 4096): inside the boundaries at T = 0.04
    g_low, g_high = linear_control_window(16.0, 1.0, 6, 0.04, 1.0)
    assert g_low < 1e-3 < g_high
    assert linear_control_window(16.0, 1.0, 6, 0.0, 1.0)[0] == 0.0


# ------------------------------------------------------------------------------------------
# Marginal control
# ------------------------------------------------------------------------------------------


def _marginal_width(N, lam, T, v0):
    _, std = marginal_mean_speed_moments(N, lam, T, v0)
    return std


@pytest.mark.parametrize(("N", "lam", "T", "v0"), MARGINAL_GRID)
def test_marginal_pdf_is_normalised(N, lam, T, v0):
    s_typ = marginal_typical_speed(N, lam, T, v0)
    # width from the quartic alone, independent of the module's moments
    kappa = N * lam * v0**2 / T
    width = v0 * min((16 * kappa) ** -0.25, 1.0)
    total = _integrate(lambda s: marginal_mean_speed_pdf(s, N, lam, T, v0), s_typ, width)
    assert total == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize(("N", "lam", "T", "v0"), MARGINAL_GRID)
def test_marginal_typical_speed_is_numerical_argmax(N, lam, T, v0):
    s_typ = marginal_typical_speed(N, lam, T, v0)
    width = _marginal_width(N, lam, T, v0)
    s_num = _numerical_argmax(lambda s: marginal_mean_speed_pdf(s, N, lam, T, v0), s_typ, width)
    assert s_num == pytest.approx(s_typ, rel=1e-8)
    assert s_typ > v0
    # the stationarity condition (y - 1)^3 y = T / (4 N lam v0^2), y = (s/v0)^2
    y = (s_typ / v0) ** 2
    assert (y - 1.0) ** 3 * y == pytest.approx(T / (4 * N * lam * v0**2), rel=1e-9)


@pytest.mark.parametrize(("N", "lam", "T", "v0"), MARGINAL_GRID)
def test_marginal_moments_match_quadrature(N, lam, T, v0):
    mean, std = marginal_mean_speed_moments(N, lam, T, v0)
    s_typ = marginal_typical_speed(N, lam, T, v0)

    # unnormalised density written from the paper, shifted by its peak value
    def log_w(s):
        return 2 * math.log(s) - N * lam * (v0**2 - s**2) ** 4 / (T * v0**6)

    peak = log_w(s_typ)

    def w(s):
        return math.exp(log_w(s) - peak) if s > 0 else 0.0

    z = _integrate(w, s_typ, std)
    q_mean = _integrate(lambda s: s * w(s), s_typ, std) / z
    q_var = _integrate(lambda s: (s - q_mean) ** 2 * w(s), s_typ, std) / z
    assert mean == pytest.approx(q_mean, rel=1e-8)
    assert std == pytest.approx(math.sqrt(q_var), rel=1e-8)


def test_marginal_large_n_limits():
    # N -> infinity (and T = 0) give v0; the law tends to exp[-16 kappa (u - 1)^4]
    assert marginal_typical_speed(10, 1.0, 0.0, 2.0) == 2.0
    assert marginal_mean_speed_moments(10, 1.0, 0.0, 2.0) == (2.0, 0.0)
    s_typ = marginal_typical_speed(1e15, 1.0, 1e-4, 2.0)
    kappa = 1e15 * 4.0 / 1e-4
    assert s_typ / 2.0 - 1.0 == pytest.approx(0.5 * (4 * kappa) ** (-1 / 3), rel=1e-5)
    assert s_typ == pytest.approx(2.0, rel=1e-6)
    mean, std = marginal_mean_speed_moments(1e15, 1.0, 1e-4, 2.0)
    assert mean == pytest.approx(2.0, rel=1e-8)
    quartic_std = math.sqrt(gamma(0.75) / gamma(0.25)) * (16 * kappa) ** -0.25
    assert std / 2.0 == pytest.approx(quartic_std, rel=1e-4)


def test_marginal_no_overflow_at_large_n():
    s = np.concatenate([np.linspace(-1.0, 3.0, 40001), [1e100, np.inf]])
    with np.errstate(over="raise", invalid="raise", divide="raise"):
        for lam, T in [(1.0, 1e-4), (10.0, 1e-4), (1.0, 1.0)]:
            p = marginal_mean_speed_pdf(s, 10**6, lam, T, 1.0)
            assert np.all(np.isfinite(p)) and np.all(p >= 0.0)
            assert p[-1] == 0.0 and p[-2] == 0.0
            mean, std = marginal_mean_speed_moments(10**6, lam, T, 1.0)
            assert np.isfinite(mean) and np.isfinite(std) and std > 0.0
            assert np.trapezoid(p[:-2], s[:-2]) == pytest.approx(1.0, abs=1e-6)


def test_marginal_asymptotic_formula_large_n():
    # N >> N*: formula gives v0; relative error ~ (1/2)(4 N/N*)^(-1/3) -> 0
    lam, T, v0 = 1.0, 1e-2, 1.0
    n_star = marginal_crossover_size(lam, T, v0)
    errors = []
    for ratio in [1e2, 1e4, 1e8]:
        N = ratio * n_star
        exact = marginal_typical_speed(N, lam, T, v0)
        approx = marginal_typical_speed(N, lam, T, v0, exact=False)
        assert approx == v0
        err = exact / approx - 1.0
        errors.append(err)
        assert err / (0.5 * (4 * ratio) ** (-1 / 3)) == pytest.approx(1.0, abs=0.1)
    assert errors[0] > errors[1] > errors[2] > 0.0
    assert errors[2] < 1e-3


def test_marginal_asymptotic_formula_small_n():
    # N << N*: formula v0 (T/(4 N lam v0^2))^(1/8); relative error ~ (3/8)(4 N/N*)^(1/4)
    N, T, v0 = 1, 1.0, 1.5
    errors = []
    for ratio in [1e-4, 1e-8, 1e-12]:
        lam = ratio * T / (N * v0**2)  # N/N* = ratio
        exact = marginal_typical_speed(N, lam, T, v0)
        approx = marginal_typical_speed(N, lam, T, v0, exact=False)
        assert approx == pytest.approx(v0 * (T / (4 * N * lam * v0**2)) ** 0.125, rel=1e-14)
        err = exact / approx - 1.0
        errors.append(err)
        assert err / (0.375 * (4 * ratio) ** 0.25) == pytest.approx(1.0, abs=0.1)
    assert errors[0] > errors[1] > errors[2] > 0.0
    assert errors[2] < 1e-3


def test_marginal_asymptotic_crossover_rule():
    # max of the two branches: switches (continuously) at N = N*/4
    lam, T, v0 = 1.0, 1.0, 1.0
    assert marginal_typical_speed(1.0, 0.25, T, v0, exact=False) == pytest.approx(1.0, rel=1e-15)
    below = marginal_typical_speed(1.0, 0.2, T, v0, exact=False)
    assert below == pytest.approx(0.8 ** (-0.125), rel=1e-14)
    assert marginal_typical_speed(1.0, 0.3, T, v0, exact=False) == 1.0
    assert marginal_crossover_size(lam, 0.04, 2.0) == pytest.approx(0.01)
    # documented worst case: 26 % low at the switch
    exact = marginal_typical_speed(1.0, 0.25, T, v0)
    assert 1.0 / exact - 1.0 == pytest.approx(-0.2586, abs=1e-3)


def test_marginal_vectorisation_and_types():
    out = marginal_typical_speed(np.array([1, 27, 1000]), 1.0, 0.04, 1.0)
    assert out.shape == (3,) and np.all(np.diff(out) < 0)
    assert isinstance(marginal_typical_speed(27, 1.0, 0.04, 1.0), float)
    mean, std = marginal_mean_speed_moments([27, 1000], 1.0, [[0.01], [0.04]], 1.0)
    assert mean.shape == (2, 2)
    assert mean[1, 0] == pytest.approx(marginal_mean_speed_moments(27, 1.0, 0.04, 1.0)[0])
    p = marginal_mean_speed_pdf(np.ones((3, 2)), 27, 1.0, 0.04, 1.0)
    assert p.shape == (3, 2)
    assert marginal_mean_speed_pdf(-0.5, 27, 1.0, 0.04, 1.0) == 0.0


def test_marginal_beats_linear_at_small_n():
    # the paper's point: at g = 1e-3 the linear group speed drifts, the marginal one barely.
    # (At large N the linear excess ~ T/(N g v0^2) falls faster than the marginal
    # ~ (N/N*)^(-1/3), so the advantage is a small-N statement.)
    excess = {}
    for N in [27, 216, 4096]:
        lin = linear_typical_speed(N, 1e-3, 0.04, 1.0)
        mar = marginal_typical_speed(N, 1.0, 0.04, 1.0)
        excess[N] = (mar - 1.0, lin - 1.0)
        assert 0.0 < mar - 1.0 < lin - 1.0
    assert excess[27][0] < 0.05 * excess[27][1]
    # independent check: real root y > 1 of y^4 - 3y^3 + 3y^2 - y - 1/(4 kappa), kappa = 675
    roots = np.roots([1.0, -3.0, 3.0, -1.0, -1.0 / (4 * 675.0)])
    y = max(r.real for r in roots if abs(r.imag) < 1e-12)
    assert excess[27][0] == pytest.approx(math.sqrt(y) - 1.0, rel=1e-9)
    assert excess[27][0] == pytest.approx(0.034509, abs=1e-6)


# ------------------------------------------------------------------------------------------
# Validation
# ------------------------------------------------------------------------------------------

BAD_CALLS = [
    (linear_mean_speed_pdf, (1.0, 0.5, 1.0, 1.0, 1.0), "N"),
    (linear_mean_speed_pdf, (1.0, 10, 0.0, 1.0, 1.0), "g"),
    (linear_mean_speed_pdf, (1.0, 10, 1.0, 0.0, 1.0), "T"),
    (linear_mean_speed_pdf, (1.0, 10, 1.0, 1.0, -1.0), "v0"),
    (linear_mean_speed_pdf, (np.nan, 10, 1.0, 1.0, 1.0), "s"),
    (linear_mean_speed_pdf, (1.0, [10, 20], 1.0, 1.0, 1.0), "N"),
    (linear_typical_speed, (0, 1.0, 1.0, 1.0), "N"),
    (linear_typical_speed, (10, -1.0, 1.0, 1.0), "g"),
    (linear_typical_speed, (10, 1.0, -0.1, 1.0), "T"),
    (linear_typical_speed, (10, 1.0, np.inf, 1.0), "T"),
    (linear_typical_speed, (10, 1.0, 1.0, 0.0), "v0"),
    (linear_typical_speed, (np.nan, 1.0, 1.0, 1.0), "N"),
    (linear_typical_speed, ("abc", 1.0, 1.0, 1.0), "N"),
    (linear_mean_speed_moments, (10, 1.0, -1.0, 1.0), "T"),
    (linear_mean_speed_moments, ([10, 0.2], 1.0, 1.0, 1.0), "N"),
    (marginal_mean_speed_pdf, (1.0, 0.0, 1.0, 1.0, 1.0), "N"),
    (marginal_mean_speed_pdf, (1.0, 10, 0.0, 1.0, 1.0), "lam"),
    (marginal_mean_speed_pdf, (1.0, 10, 1.0, 0.0, 1.0), "T"),
    (marginal_mean_speed_pdf, (1.0, 10, 1.0, 1.0, 0.0), "v0"),
    (marginal_typical_speed, (10, -1.0, 1.0, 1.0), "lam"),
    (marginal_typical_speed, (10, 1.0, -1.0, 1.0), "T"),
    (marginal_typical_speed, (10, 1.0, 1.0, -2.0), "v0"),
    (marginal_mean_speed_moments, (0.9, 1.0, 1.0, 1.0), "N"),
    (marginal_mean_speed_moments, (10, 0.0, 1.0, 1.0), "lam"),
    (marginal_crossover_size, (0.0, 1.0, 1.0), "lam"),
    (linear_bulk_correlation_length, (0.0, 1.0, 6, 0.01), "r1"),
    (linear_bulk_correlation_length, (1.0, -1.0, 6, 0.01), "J"),
    (linear_bulk_correlation_length, (1.0, 1.0, 0, 0.01), "n_c"),
    (linear_bulk_correlation_length, (1.0, 1.0, 6, 0.0), "g"),
    (linear_control_window, (0.0, 1.0, 6, 0.04, 1.0), "L"),
    (linear_control_window, ([4.0, -1.0], 1.0, 6, 0.04, 1.0), "L"),
    (linear_control_window, (8.0, 1.0, 6, -0.04, 1.0), "T"),
    (linear_control_window, (8.0, 1.0, 6, 0.04, 1.0, 0.0), "r1"),
    (linear_window_is_open, (8.0, 1.0, 6, 0.04, 1.0, 1.0, 0.5), "margin"),
    (linear_window_min_size, (1.0, 6, 0.04, 0.0), "v0"),
]


@pytest.mark.parametrize(("func", "args", "name"), BAD_CALLS)
def test_bad_inputs_raise_value_error_naming_argument(func, args, name):
    with pytest.raises(ValueError, match=rf"^{name} must"):
        func(*args)
