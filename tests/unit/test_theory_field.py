"""Exact identities of the lattice speed-field theory (flockenv.theory.field)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import solve_discrete_lyapunov

from flockenv.observables.correlation import (
    SpeedCorrelation,
    correlation_length,
    scalar_correlation_counts,
)
from flockenv.theory.field import (
    WATSON_W,
    lattice_correlation_length,
    lattice_laplacian_eigenvalues,
    lattice_speed_correlation,
    lattice_speed_covariance,
    lattice_speed_variance,
    linear_lattice_correlation_length,
    marginal_correlation_length,
    marginal_effective_stiffness,
    marginal_xi_ratio,
    massless_correlation_length,
    watson_integral,
)

BOX = (3, 4, 5)


def _sites(box):
    axes = [np.arange(n, dtype=float) for n in box]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def _dense_laplacian(box):
    """Graph Laplacian of the periodic 6-neighbour lattice, built site by site."""
    n = int(np.prod(box))
    idx = np.arange(n).reshape(box)
    lap = 6.0 * np.eye(n)
    for a in range(3):
        for shift in (1, -1):
            j = np.roll(idx, shift, axis=a).ravel()
            lap[idx.ravel(), j] -= 1.0
    return lap


def _dense_from_grid(G, box):
    """Matrix G(x_j - x_i) of a function on the periodic displacement grid."""
    s = _sites(box).astype(int)
    d = (s[None, :, :] - s[:, None, :]) % np.asarray(box)
    return G[d[..., 0], d[..., 1], d[..., 2]]


# --------------------------------------------------------------------------------------------
# Covariance: FFT vs dense linear algebra
# --------------------------------------------------------------------------------------------


def test_eigenvalues_are_those_of_the_dense_laplacian():
    lam = np.sort(lattice_laplacian_eigenvalues(BOX).ravel())
    dense = np.linalg.eigvalsh(_dense_laplacian(BOX))
    np.testing.assert_allclose(lam, dense, atol=1e-12)


def test_massless_covariance_is_the_pseudo_inverse_of_the_laplacian():
    T, J = 0.7, 1.3
    G = lattice_speed_covariance(BOX, J=J, T=T)
    want = T * np.linalg.pinv(J * _dense_laplacian(BOX))
    np.testing.assert_allclose(_dense_from_grid(G, BOX), want, rtol=0, atol=1e-12)


def test_massive_covariance_is_the_projected_inverse():
    # Subtracting the mean speed is the projector P = I - 11^T/N applied to delta.
    T, J, g = 0.3, 1.0, 0.25
    n = int(np.prod(BOX))
    P = np.eye(n) - np.full((n, n), 1.0 / n)
    want = P @ (T * np.linalg.inv(J * _dense_laplacian(BOX) + 2 * g * np.eye(n))) @ P
    G = lattice_speed_covariance(BOX, g=g, J=J, T=T)
    np.testing.assert_allclose(_dense_from_grid(G, BOX), want, rtol=0, atol=1e-12)


def test_euler_covariance_solves_the_discrete_lyapunov_equation():
    # delta' = (1 - dt A) delta + sqrt(2 T dt) xi has Sigma = M Sigma M^T + 2 T dt I.
    T, J, g, dt = 0.2, 1.0, 0.1, 0.05
    n = int(np.prod(BOX))
    M = np.eye(n) - dt * (J * _dense_laplacian(BOX) + 2 * g * np.eye(n))
    sigma = solve_discrete_lyapunov(M, 2 * T * dt * np.eye(n))
    P = np.eye(n) - np.full((n, n), 1.0 / n)
    G = lattice_speed_covariance(BOX, g=g, J=J, T=T, dt=dt)
    np.testing.assert_allclose(_dense_from_grid(G, BOX), P @ sigma @ P, rtol=0, atol=1e-12)
    # ... and the full local variance, uniform mode included, is its diagonal.
    var = lattice_speed_variance(BOX, g=g, J=J, T=T, dt=dt)
    assert var == pytest.approx(float(np.mean(np.diag(sigma))), rel=1e-12)


# --------------------------------------------------------------------------------------------
# Expected C(r): the observable's bins and estimator
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("box", [BOX, (6, 6, 6), (8, 4, 4)])
def test_bins_and_pair_counts_are_the_observables(box):
    pos = _sites(box) + 0.5
    edges, _, cnt = scalar_correlation_counts(pos, np.ones(len(pos)), box, 0.25, method="exact")
    r, _, n_pairs = lattice_speed_correlation(box)
    np.testing.assert_array_equal(r, 0.5 * (edges[:-1] + edges[1:]))
    np.testing.assert_array_equal(n_pairs, cnt)


def test_expected_numerator_equals_the_observable_on_the_eigenmodes():
    # E[sum_{pairs in b} dv_i dv_j] = sum_m mu_m num_b(u_m) for Sigma = sum_m mu_m u_m u_m^T:
    # the observable's own kernel evaluated on the eigenvectors.
    g = 0.05
    G = lattice_speed_covariance(BOX, g=g)
    mu, u = np.linalg.eigh(_dense_from_grid(G, BOX))
    pos = _sites(BOX) + 0.5
    num = 0.0
    for m in range(mu.size):
        _, nb, cnt = scalar_correlation_counts(pos, u[:, m], BOX, 0.25, method="exact")
        num = num + mu[m] * nb
    _, C, n_pairs = lattice_speed_correlation(BOX, g=g)
    ok = n_pairs > 0
    np.testing.assert_allclose(C[ok], num[ok] / cnt[ok], rtol=0, atol=1e-13)


def test_sum_rule_of_the_expected_correlation():
    # sum_b num_b = -sum_i dv_i^2: the expected version is -N G(0).
    box = (5, 6, 7)
    _, C, n_pairs = lattice_speed_correlation(box, g=0.0, T=2.0)
    G0 = lattice_speed_covariance(box, T=2.0)[0, 0, 0]
    ok = n_pairs > 0
    assert float(np.sum(C[ok] * n_pairs[ok])) == pytest.approx(-np.prod(box) * G0, rel=1e-12)


def test_expected_C_matches_gaussian_samples():
    """Samples drawn from the covariance, measured by the observable; 4 SE per bin.

    The per-bin SE is the sample standard deviation of C_b over the 1500 draws divided by
    sqrt(1500); with ~20 bins the chance that any deviates by 4 SE is ~1e-3.
    """
    L, g, n_s = 6, 0.02, 1500
    lam = lattice_laplacian_eigenvalues(L)
    amp = np.zeros_like(lam)
    amp.ravel()[1:] = 1.0 / np.sqrt(lam.ravel()[1:] + 2 * g)
    rng = np.random.default_rng(7)
    pos = _sites((L, L, L)) + 0.5
    sc = SpeedCorrelation(dr=0.25, method="exact", min_pairs=22)
    cs = []
    for _ in range(n_s):
        x = np.fft.ifftn(amp * np.fft.fftn(rng.standard_normal(lam.shape))).real.ravel()
        sc.compute(pos, None, L, values=x - x.mean())
        cs.append(sc.C)
    cs = np.array(cs)
    _, C, n_pairs = lattice_speed_correlation(L, g=g, T=1.0)
    ok = n_pairs > 0
    mean, se = cs[:, ok].mean(0), cs[:, ok].std(0, ddof=1) / math.sqrt(n_s)
    assert np.all(np.abs(mean - C[ok]) <= 4.0 * se)


def test_xi_is_eq17_of_the_expected_C_and_independent_of_T_and_J():
    box = (8, 8, 8)
    r, C, n = lattice_speed_correlation(box, g=0.01, T=3.0, J=2.0)
    xi, _ = correlation_length(r, C, n, math.ceil(0.1 * 512))
    assert lattice_correlation_length(box, g=0.01, J=2.0) == pytest.approx(xi, rel=1e-14)
    # g enters only as 2g/J: (g, J) -> (2g, 2J) changes nothing.
    assert linear_lattice_correlation_length(0.02, box, J=4.0) == pytest.approx(xi, rel=1e-12)


def test_jitter_splits_a_shell_on_a_bin_edge_in_half_and_vanishes_smoothly():
    r, _, n0 = lattice_speed_correlation(8)
    _, _, n1 = lattice_speed_correlation(8, pair_jitter=1e-4)
    # The 6 nearest neighbours at r = 1 = 4 dr: all in [1, 1.25) on the exact lattice,
    # half (to O(sigma)) in [0.75, 1) with any jitter.
    assert n0[3] == 0 and n0[4] == 6 * 512
    assert n1[3] / 512 == pytest.approx(3.0, abs=1e-3)
    # A shell off the edges (sqrt(2) in [1.25, 1.5)) is unaffected by a tiny jitter.
    assert n1[5] == pytest.approx(n0[5], rel=1e-12)
    assert float(np.sum(n1)) == pytest.approx(float(np.sum(n0)), rel=1e-12)


# --------------------------------------------------------------------------------------------
# Watson's constant and the infinite lattice
# --------------------------------------------------------------------------------------------


def test_watson_constant_equals_the_closed_form():
    # Watson (1939): W_sc = sqrt(6)/(32 pi^3) G(1/24) G(5/24) G(7/24) G(11/24) = 1.51638...
    # is int d^3k/(2 pi)^3 of 1 / (1 - sum cos k_a / 3) = 6 / lambda_k.
    gam = math.gamma
    w_sc = math.sqrt(6) / (32 * math.pi**3) * gam(1 / 24) * gam(5 / 24) * gam(7 / 24) * gam(11 / 24)
    assert watson_integral(0.0) == pytest.approx(w_sc / 6, rel=1e-10)
    assert WATSON_W == pytest.approx(w_sc / 6, rel=1e-12)


@pytest.mark.parametrize("dt", [0.0, 0.01])
def test_massive_lattice_sum_converges_to_the_integral(dt):
    # For m^2 = 2g/J = 1 the full lattice sum (k = 0 included: it is one sample point of
    # the smooth periodic integrand) differs from the integral by ~exp(-0.96 L).
    g = 0.5
    box_var = lattice_speed_variance(40, g=g, T=1.0, dt=dt)
    inf_var = lattice_speed_variance(None, g=g, T=1.0, dt=dt)
    assert box_var == pytest.approx(inf_var, rel=1e-12)


def test_massless_variance_of_a_large_box_approaches_watson():
    # (1/N) sum_{k != 0} 1/lambda_k = W - c/L + O(L^-3) with c = 2.837297/(4 pi), the
    # simple-cubic constant of the periodic (Ewald) finite-size correction of the lattice
    # Green's function; the relative error of L (W - v_L) / c falls like L^-2.
    c = 2.837297479 / (4 * math.pi)
    for L, tol in ((16, 1e-3), (64, 1e-4)):
        v = lattice_speed_variance(L, g=0.0, T=1.0, uniform_mode=False)
        assert L * (WATSON_W - v) == pytest.approx(c, rel=tol)


# --------------------------------------------------------------------------------------------
# Hartree closure of marginal control
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kw",
    [{"box": 8}, {"box": (16, 4, 4), "dt": 0.01}, {"N": 64}, {}, {"box": 6, "uniform_mode": False}],
)
def test_fixed_point_satisfies_its_equation(kw):
    lam, T, J, v0 = 0.7, 0.003, 1.2, 0.5
    geff = marginal_effective_stiffness(lam, T, J, v0, **kw)
    box, N = kw.get("box"), kw.get("N")
    uni = kw.get("uniform_mode", True) and (box is not None or N is not None)
    var = lattice_speed_variance(box, g=geff, J=J, T=T, N=N, uniform_mode=uni, dt=kw.get("dt", 0))
    assert geff == pytest.approx(96 * lam * var / v0**2, rel=1e-12)


def test_fixed_point_is_vectorised_and_monotone():
    lams = np.array([[0.0, 0.01], [0.1, 1.0]])
    ge = marginal_effective_stiffness(lams, 0.01, box=8)
    assert ge.shape == (2, 2) and ge[0, 0] == 0.0
    for idx, lm in np.ndenumerate(lams):
        assert ge[idx] == marginal_effective_stiffness(float(lm), 0.01, box=8)
    flat = ge.ravel()
    assert np.all(np.diff(flat) > 0)


def test_fixed_point_depends_on_tau_only():
    # v -> a v, v0 -> a v0, T -> a^2 T is a symmetry of the dynamics; lam is invariant.
    a = 0.1
    g1 = marginal_effective_stiffness(0.3, 0.02, 1.0, 1.0, box=8)
    g2 = marginal_effective_stiffness(0.3, 0.02 * a * a, 1.0, a, box=8)
    assert g2 == pytest.approx(g1, rel=1e-12)


def test_small_lam_infinite_lattice_limit():
    # g_eff -> 96 W lam tau / J as lam -> 0 (no uniform mode): 24.26 lam tau / J.
    lam, tau, J = 1e-9, 0.01, 2.0
    assert marginal_effective_stiffness(lam, tau, J) == pytest.approx(
        96 * WATSON_W * lam * tau / J, rel=1e-5
    )


def test_small_lam_finite_box_is_dominated_by_the_uniform_mode():
    # With g_eff -> 0 the k = 0 term T/(2 g N) dominates: g_eff^2 -> 48 lam T / (N v0^2).
    lam, T, L = 1e-12, 0.01, 6
    ge = marginal_effective_stiffness(lam, T, box=L)
    assert ge == pytest.approx(math.sqrt(48 * lam * T / L**3), rel=1e-4)


def test_limits_recover_the_massless_reference():
    for box in (6, (12, 4, 4)):
        ref = massless_correlation_length(box)
        assert linear_lattice_correlation_length(1e-12, box) == pytest.approx(ref, rel=1e-9)
        assert marginal_correlation_length(1e-14, 0.01, box) == pytest.approx(ref, rel=1e-6)
        assert marginal_xi_ratio(1e-14, 0.01, box) == pytest.approx(1.0, rel=1e-6)


def test_mass_shortens_xi():
    xs = [linear_lattice_correlation_length(g, 12) for g in (0.0, 0.01, 0.1, 1.0)]
    assert all(a > b for a, b in zip(xs, xs[1:], strict=False))
    r = marginal_xi_ratio([0.1, 1.0, 10.0], 0.002, 12)
    assert np.all(np.diff(r) < 0) and np.all(r < 1.0)


# --------------------------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: lattice_speed_covariance(8, T=-1.0), "T"),
        (lambda: lattice_speed_covariance(8, g=-0.1), "g"),
        (lambda: lattice_speed_covariance(8, J=0.0), "J"),
        (lambda: lattice_speed_covariance(8, dt=0.2), "dt"),
        (lambda: lattice_speed_covariance(4.5), "box"),
        (lambda: lattice_speed_covariance((8, 8)), "box"),
        (lambda: lattice_speed_covariance(2), "box"),
        (lambda: lattice_speed_covariance((8, 8, "a")), "box"),
        (lambda: lattice_speed_covariance("8"), "box"),
        (lambda: lattice_speed_covariance(True), "box"),
        (lambda: massless_correlation_length(8, dr=0.0), "dr"),
        (lambda: massless_correlation_length(8, dr=-0.25), "dr"),
        (lambda: massless_correlation_length(8, pair_jitter=-0.1), "pair_jitter"),
        (lambda: massless_correlation_length(8, min_pairs_per_bird=-1), "min_pairs_per_bird"),
        (lambda: linear_lattice_correlation_length(float("nan"), 8), "g"),
        (lambda: marginal_effective_stiffness(-0.1, 0.01), "lam"),
        (lambda: marginal_effective_stiffness(0.1, -0.01), "T"),
        (lambda: marginal_effective_stiffness(0.1, 0.01, v0=0.0), "v0"),
        (lambda: marginal_effective_stiffness(0.1, 0.01, N=0.5), "N"),
        (lambda: marginal_effective_stiffness(0.1, 0.01, box=(3, 3, 2)), "box"),
        (lambda: marginal_correlation_length(0.1, 0.01, 8, dr=0), "dr"),
        (lambda: watson_integral(-1.0), "m2"),
    ],
)
def test_bad_input_raises_value_error_naming_the_argument(call, name):
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        call()


def test_marginal_speed_shift_is_the_gaussian_closure_of_the_quartic_force_term():
    from flockenv.theory import (
        WATSON_W,
        lattice_speed_variance,
        marginal_effective_stiffness,
        marginal_speed_shift,
    )

    box = (8, 8, 8)
    geff = marginal_effective_stiffness(0.3, 0.05, box=box, uniform_mode=False)
    var = lattice_speed_variance(box, g=geff, T=0.05, uniform_mode=False)
    assert marginal_speed_shift(0.3, 0.05, box) == pytest.approx(-2.5 * var, rel=1e-12)
    # Depends on tau = T / v0^2 only (v -> a v, T -> a^2 T).
    assert marginal_speed_shift(0.3, 0.05 * 0.01, box, v0=0.1) == pytest.approx(
        marginal_speed_shift(0.3, 0.05, box), rel=1e-9
    )
    # Small lam on the infinite lattice: -2.5 W tau.
    assert marginal_speed_shift(1e-9, 0.02) == pytest.approx(-2.5 * WATSON_W * 0.02, rel=1e-4)
    assert marginal_speed_shift(0.0, 0.05, box) == 0.0
    with pytest.raises(ValueError, match="lam"):
        marginal_speed_shift(-1.0, 0.05, box)


def test_marginal_drift_is_the_paper_ps_mean_plus_the_local_shift():
    from flockenv.theory import marginal_drift, marginal_mean_speed_moments, marginal_speed_shift

    box = (4, 3, 3)
    lam, T, v0 = 0.02, 5e-4, 0.1
    mean = float(marginal_mean_speed_moments(36, lam, T, v0)[0])
    assert marginal_drift(lam, T, box, v0=v0) == pytest.approx(
        mean / v0 - 1.0 + marginal_speed_shift(lam, T, box, v0=v0), rel=0, abs=1e-15
    )
    with pytest.raises(ValueError, match="box"):
        marginal_drift(lam, T, (2, 3, 3))
