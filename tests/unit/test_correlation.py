"""Eq. (15) speed correlation and eq. (17) correlation length."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest
from scipy.integrate import quad

from flockenv.observables.correlation import (
    FAST_R_EXACT,
    SERIAL_MAX_N,
    SpeedCorrelation,
    correlation_length,
    scalar_correlation_counts,
    speed_correlation,
    speed_correlation_counts,
    speed_fluctuations,
)
from flockenv.observables.synthetic import synthetic_flock


def _numpy_pairs(pos, w, box, dr, r_max=None):
    """Plain numpy reference: all ordered pairs i != j, minimum image."""
    box = np.broadcast_to(np.asarray(box, dtype=float), (3,))
    d = np.stack([np.subtract.outer(pos[:, a], pos[:, a]) for a in range(3)], axis=-1)
    d -= box * np.rint(d / box)
    r = np.sqrt(np.sum(d * d, axis=-1))
    keep = ~np.eye(len(pos), dtype=bool)
    if r_max is None:
        nbins = math.ceil(math.sqrt(np.sum((box / 2) ** 2)) / dr - 1e-9)
    else:
        nbins = math.ceil(r_max / dr - 1e-9)
        keep &= r <= nbins * dr  # r_max rounded up to whole bins, last bin closed
    b = np.minimum((r[keep] / dr).astype(np.int64), nbins - 1)
    ww = np.multiply.outer(w, w)[keep]
    return np.bincount(b, weights=ww, minlength=nbins), np.bincount(b, minlength=nbins)


@pytest.mark.parametrize("box", [5.0, (4.0, 5.5, 7.0)])
@pytest.mark.parametrize("r_max", [None, 1.6])
def test_exact_kernel_matches_numpy_bruteforce(box, r_max):
    rng = np.random.default_rng(3)
    b = np.broadcast_to(np.asarray(box, dtype=float), (3,))
    pos = rng.uniform(0, 1, size=(200, 3)) * b
    w = rng.normal(size=200)
    edges, num, cnt = scalar_correlation_counts(pos, w, box, dr=0.25, r_max=r_max, method="exact")
    ref_num, ref_cnt = _numpy_pairs(pos, w, box, 0.25, r_max)
    assert edges.size - 1 == ref_num.size
    np.testing.assert_array_equal(cnt, ref_cnt)
    np.testing.assert_allclose(num, ref_num, rtol=1e-12, atol=1e-11)
    if r_max is None:
        assert cnt.sum() == 200 * 199


@pytest.mark.parametrize("box", [5.0, (4.0, 5.5, 7.0)])
def test_fast_is_exact_below_r_exact(box):
    # Below r_exact the fast estimator bins every pair by its true distance.
    rng = np.random.default_rng(4)
    b = np.broadcast_to(np.asarray(box, dtype=float), (3,))
    pos = rng.uniform(0, 1, size=(300, 3)) * b
    w = rng.normal(size=300)
    # reach = r_exact + |h| = 1.93 < L/2: the grid path runs, with 2 cells along some axes.
    edges, num, cnt = scalar_correlation_counts(
        pos, w, box, dr=0.25, method="fast", grid_spacing=0.25, r_exact=1.5
    )
    ref_num, ref_cnt = _numpy_pairs(pos, w, box, 0.25)
    below = edges[1:] <= 1.5
    np.testing.assert_array_equal(cnt[below], ref_cnt[below])
    np.testing.assert_allclose(num[below], ref_num[below], rtol=1e-10, atol=1e-10)
    # Above r_exact pairs are binned by grid displacement: counts differ somewhere.
    assert np.any(cnt[~below] != ref_cnt[~below])
    # Every pair lands in exactly one bin.
    assert cnt.sum() == 300 * 299
    assert np.all(cnt >= 0)


def test_fast_falls_back_to_exact_in_small_boxes():
    # A side below 2 (r_exact + |h|) = 2 (2 + 0.1) cannot use the image-shift cell loop.
    rng = np.random.default_rng(8)
    pos = rng.uniform(0, 1, size=(150, 3)) * np.array([4.0, 6.0, 6.0])
    w = rng.normal(size=150)
    box = (4.0, 6.0, 6.0)
    fast = scalar_correlation_counts(pos, w, box, method="fast", r_exact=2.0)
    exact = scalar_correlation_counts(pos, w, box, method="exact")
    np.testing.assert_array_equal(fast[2], exact[2])
    np.testing.assert_array_equal(fast[1], exact[1])


@pytest.mark.parametrize("method", ["exact", "fast"])
@pytest.mark.parametrize("box", [9.0, (8.0, 10.0, 12.5)])
def test_sum_rule(method, box):
    # sum_{i != j} dv_i dv_j = (sum dv)^2 - sum dv^2 = -sum dv^2 when bins cover all pairs.
    n = 900
    rng = np.random.default_rng(5)
    b = np.broadcast_to(np.asarray(box, dtype=float), (3,))
    pos = rng.uniform(0, 1, size=(n, 3)) * b
    vel = rng.normal(size=(n, 3)) * 0.1 + np.array([1.0, 0.0, 0.0])
    _, num, cnt = speed_correlation_counts(pos, vel, box, method=method)
    dv = speed_fluctuations(vel)
    target = -np.dot(dv, dv)
    assert abs(num.sum() / target - 1.0) < 1e-10
    assert cnt.sum() == n * (n - 1)


def test_sum_rule_fast_ordered_flock():
    pos, vel, box = synthetic_flock(16, seed=2)
    _, num, cnt = speed_correlation_counts(pos, vel, box, method="fast")
    dv = speed_fluctuations(vel)
    assert abs(num.sum() / -np.dot(dv, dv) - 1.0) < 1e-10
    assert cnt.sum() == 4096 * 4095


@pytest.mark.parametrize("method", ["exact", "fast"])
def test_iid_speeds_are_uncorrelated(method):
    # For iid zero-mean w with variance s^2 the products w_i w_j of distinct pairs are
    # uncorrelated (E[w_i w_j w_i w_k] = s^2 E[w_j] E[w_k] = 0 for j != k), so a bin with
    # n_b ordered = n_b/2 unordered pairs has Var C_b = 4 (n_b/2) s^4 / n_b^2 = 2 s^4 / n_b,
    # i.e. sigma_b = s^2 / sqrt(n_b/2). Centring on the sample mean shifts E[C] by
    # -s^2/(N-1), negligible here. Bins are disjoint pair sets, hence uncorrelated.
    n = 3000
    rng = np.random.default_rng(6)
    L = n ** (1 / 3)
    pos = rng.uniform(0, L, size=(n, 3))
    speed = 1.0 + 0.1 * rng.normal(size=n)
    vel = np.zeros((n, 3))
    vel[:, 0] = speed
    _, num, cnt = speed_correlation_counts(pos, vel, L, dr=0.25, method=method)
    var = speed_fluctuations(vel).var()
    use = cnt >= 200  # enough pairs for the Gaussian tail estimate
    assert use.sum() > 20
    z = (num[use] / cnt[use]) / (var / np.sqrt(cnt[use] / 2.0))
    assert np.max(np.abs(z)) < 5.0
    # Mean of z^2 over m bins: 1 +- sqrt(2/m) (~0.2 here).
    assert 0.4 < np.mean(z * z) < 1.8


def test_correlation_length_linear_decay_is_r0_over_3():
    # Paper: a linear decay C = c (1 - r/r0) gives xi = r0/3 (exact for our
    # piecewise-linear integration), with r0 on or off the sample grid, and across NaN bins.
    for r0 in (10.0, 9.9):
        r = np.linspace(0.0, 12.0, 49)
        c = 0.7 * (1.0 - r / r0)
        xi, z = correlation_length(r, c)
        assert z == pytest.approx(r0, rel=1e-12)
        assert xi == pytest.approx(r0 / 3.0, rel=1e-12)
        c[[3, 4, 20]] = np.nan
        xi, z = correlation_length(r, c)
        assert xi == pytest.approx(r0 / 3.0, rel=1e-12)


def test_correlation_length_shifted_exponential_matches_analytic():
    # C = exp(-r/a) - c crosses zero at r0 = -a ln c; eq. (17) in closed form.
    a, c = 2.0, 0.1
    r0 = -a * math.log(c)
    den = a * (1.0 - c) - c * r0
    num = a * a * (1.0 - c * (1.0 + r0 / a)) - c * r0 * r0 / 2.0
    f = lambda x: math.exp(-x / a) - c  # noqa: E731
    assert num / den == pytest.approx(
        quad(lambda x: x * f(x), 0, r0)[0] / quad(f, 0, r0)[0], rel=1e-12
    )
    r = np.linspace(0.0, 3 * r0, 6001)
    xi, z = correlation_length(r, np.exp(-r / a) - c)
    assert z == pytest.approx(r0, rel=1e-6)
    # Second-order discretisation: h = 0.0023, error ~ h^2 / a^2 ~ 1e-6.
    assert xi == pytest.approx(num / den, rel=1e-5)


def test_correlation_length_pure_exponential_recovers_xi_hat():
    # No zero crossing: full range, r0 = NaN. Truncation at R = 40 a changes
    # xi/a = [1 - e^-x (1 + x)] / (1 - e^-x) by 40 e^-40 ~ 2e-16; grid error ~ (h/a)^2 / 12.
    a = 1.5
    r = np.linspace(0.0, 40 * a, 40001)
    xi, z = correlation_length(r, np.exp(-r / a))
    assert math.isnan(z)
    assert xi == pytest.approx(a, rel=1e-6)


def test_correlation_length_special_cases():
    r = np.arange(10) * 0.25 + 0.125
    assert correlation_length(r, -np.ones(10)) == (0.0, 0.0)
    xi, z = correlation_length(r, np.full(10, np.nan))
    assert math.isnan(xi) and math.isnan(z)
    c = np.linspace(1.0, -1.0, 10)
    c[0] = np.nan  # leading NaN: the first valid sample is held down to r = 0
    xi, z = correlation_length(r, c)
    assert 0.0 < xi < z < r[-1]
    with pytest.raises(ValueError, match="r must"):
        correlation_length(r[::-1], c)
    with pytest.raises(ValueError, match="equal length"):
        correlation_length(r, c[:-1])


def test_correlation_length_ignores_sparse_bins_given_counts():
    r = np.arange(40) * 0.25 + 0.125
    c = 1.0 - r / 6.0
    c[:2] = np.nan  # empty core
    c[2] = -0.3  # one pair, negative product
    cnt = np.full(40, 5000)
    cnt[:2], cnt[2] = 0, 2
    assert correlation_length(r, c) == (0.0, 0.0)
    xi, r0 = correlation_length(r, c, cnt)
    assert r0 == pytest.approx(6.0, rel=1e-12)
    xi_ref, _ = correlation_length(r[3:], c[3:])
    assert xi == pytest.approx(xi_ref, rel=1e-12)
    # min_pairs = 0 restores the plain reading.
    assert correlation_length(r, c, cnt, min_pairs=0) == (0.0, 0.0)


def test_speed_correlation_class_on_jittered_lattice_is_robust():
    # Seed 5: the first non-empty bin holds one pair with dv_i dv_j < 0 (xi = 0 read plainly).
    pos, vel, box = synthetic_flock(16, kind="short_range", seed=5, jitter=0.1)
    r, c = speed_correlation(pos, vel, box, method="exact")
    assert correlation_length(r, c) == (0.0, 0.0)
    sc = SpeedCorrelation(method="exact").compute(pos, vel, box)
    assert 1.0 < sc.xi < 2.0 and 4.0 < sc.r0 < 8.0


@pytest.mark.parametrize(
    ("kind", "n_side"),
    [("scale_free", 16), ("short_range", 16), ("scale_free", 32), ("short_range", 24)],
)
def test_fast_matches_exact_xi_on_ordered_flocks(kind, n_side):
    # N = 4096, 13824 and 32768 (the exact reference costs ~1 s at 32768). Measured
    # |xi_fast/xi_exact - 1| <= 2e-3 over 78 snapshots at N = 4096 and 32768 (module
    # docstring of flockenv.observables.correlation).
    pos, vel, box = synthetic_flock(n_side, kind=kind, seed=11)
    r, ce = speed_correlation(pos, vel, box, method="exact")
    _, cf = speed_correlation(pos, vel, box, method="fast")
    xe, r0e = correlation_length(r, ce)
    xf, r0f = correlation_length(r, cf)
    assert 0.05 * n_side < xe < 0.2 * n_side  # a long-range-ish field, for the record
    assert abs(xf / xe - 1.0) < 0.01
    # r0 sits where C is small and flat (short-range kind), so it moves more than xi:
    # measured up to 2 % at N = 4096.
    assert abs(r0f / r0e - 1.0) < 0.03
    # The short-range part is exact.
    below = r + 0.125 <= FAST_R_EXACT  # density 1: a = 1
    np.testing.assert_allclose(cf[below], ce[below], rtol=1e-9, atol=1e-15)


def test_scale_free_snapshot_crosses_zero_near_l_over_3():
    pos, vel, box = synthetic_flock(16, kind="scale_free", seed=11)
    sc = SpeedCorrelation(method="exact").compute(pos, vel, box)
    assert 16 / 5 < sc.r0 < 16 / 2
    assert sc.xi == pytest.approx(correlation_length(sc.r, sc.C, sc.n_pairs)[0], rel=1e-12)
    np.testing.assert_array_equal(sc.C, sc.numerator / sc.n_pairs)


def test_deterministic_across_threads():
    pos, vel, box = synthetic_flock(12, seed=3)
    prev = numba.get_num_threads()
    try:
        out = []
        for t in (1, prev):
            numba.set_num_threads(t)
            for method in ("exact", "fast"):
                out.append(speed_correlation_counts(pos, vel, box, method=method)[1])
    finally:
        numba.set_num_threads(prev)
    np.testing.assert_array_equal(out[0], out[2])
    np.testing.assert_array_equal(out[1], out[3])


@pytest.mark.parametrize("n", [27, SERIAL_MAX_N, SERIAL_MAX_N + 1, 300])
def test_serial_and_threaded_pair_kernels_give_the_same_bits(n):
    # Flocks up to SERIAL_MAX_N take the single-threaded compilation; the threaded one
    # must give the same bits, so the dispatch threshold never shows in a result.
    from flockenv.observables import _correlation_kernels as K
    from flockenv.observables.correlation import _bins, _triangle_chunks

    rng = np.random.default_rng(n)
    box = np.array([4.0, 5.0, 6.5])
    pos = rng.random((n, 3)) * box
    w = rng.normal(size=n)
    edges, r_hi2 = _bins(box, 0.25, None)
    args = (pos, w, box, 4.0, edges.size - 1, r_hi2, _triangle_chunks(n))
    threaded, serial = K.all_pairs_histogram(*args), K.all_pairs_histogram_serial(*args)
    np.testing.assert_array_equal(threaded[0], serial[0])
    np.testing.assert_array_equal(threaded[1], serial[1])
    ref_num, ref_cnt = _numpy_pairs(pos, w, box, 0.25)
    np.testing.assert_array_equal(serial[1], ref_cnt)
    np.testing.assert_allclose(serial[0], ref_num, rtol=1e-12, atol=1e-12 * n * n)


def _one_pass_pairs(pos, w, box, dr, nbins, r_hi2, row_bounds):
    # Plain-Python twin of all_pairs_histogram in its summation order: per chunk, rows
    # i in order, partners j > i in increasing order, each pair added to its chunk's
    # row as it is met; the rows summed in chunk order.
    half = 0.5 * box
    num = [[0.0] * nbins for _ in range(len(row_bounds) - 1)]
    cnt = [[0] * nbins for _ in range(len(row_bounds) - 1)]
    for c in range(len(row_bounds) - 1):
        for i in range(int(row_bounds[c]), int(row_bounds[c + 1])):
            for j in range(i + 1, len(pos)):
                r2 = 0.0
                for a in range(3):
                    d = float(pos[j, a] - pos[i, a])
                    d = d - box[a] if d > half[a] else d + box[a] if d < -half[a] else d
                    r2 = r2 + d * d if a else d * d
                if r2 > r_hi2:
                    continue
                b = min(int(math.sqrt(r2) * (1.0 / dr)), nbins - 1)
                num[c][b] += float(w[i] * w[j])
                cnt[c][b] += 1
    out_num, out_cnt = [0.0] * nbins, [0] * nbins
    for c in range(len(num)):
        for b in range(nbins):
            out_num[b] += num[c][b]
            out_cnt[b] += cnt[c][b]
    return 2.0 * np.array(out_num), 2 * np.array(out_cnt, dtype=np.int64)


@pytest.mark.parametrize("r_max", [None, 1.3])
@pytest.mark.parametrize("n", [27, 150])
def test_pair_kernel_adds_in_the_one_pass_order(n, r_max):
    # The kernel finds the bins of a row's partners in one loop and adds them in a
    # second (so that the distance loop vectorises); the sums must be bitwise those of
    # adding each pair as it is met, in increasing (i, j) order per chunk.
    from flockenv.observables import _correlation_kernels as K
    from flockenv.observables.correlation import _bins, _triangle_chunks

    rng = np.random.default_rng(100 + n)
    box = np.array([3.0, 3.5, 4.0]) if n < 100 else np.array([16.0, 4.0, 4.0])
    pos = rng.random((n, 3)) * box
    w = rng.normal(size=n)
    edges, r_hi2 = _bins(box, 0.25, r_max)
    chunks = _triangle_chunks(n)
    ref_num, ref_cnt = _one_pass_pairs(pos, w, box, 0.25, edges.size - 1, r_hi2, chunks)
    for kernel in (K.all_pairs_histogram, K.all_pairs_histogram_serial):
        num, cnt = kernel(pos, w, box, 4.0, edges.size - 1, r_hi2, chunks)
        np.testing.assert_array_equal(num, ref_num)
        np.testing.assert_array_equal(cnt, ref_cnt)


@pytest.mark.parametrize("shape", [(6, 5, 4), (7, 7, 9), (1, 4, 3)], ids=str)
def test_packed_transform_gives_both_autocorrelations(shape):
    # The fast estimator packs the dv field (real part) and the counts (imaginary part)
    # into one complex grid; split_power turns its FFT into |FFT a|^2 + i |FFT b|^2 in
    # place, and the inverse FFT then holds both periodic autocorrelations, here
    # against their definition sum_x a(x) a(x + k) by explicit shifts.
    import scipy.fft

    from flockenv.observables import _correlation_kernels as K

    rng = np.random.default_rng(sum(shape))
    a, b = rng.normal(size=shape), rng.integers(0, 4, size=shape).astype(float)
    f = scipy.fft.fftn(a + 1j * b)
    K.split_power(f)
    packed = scipy.fft.ifftn(f)
    for field, got in ((a, packed.real), (b, packed.imag)):
        want = np.empty(shape)
        for k in np.ndindex(*shape):
            want[k] = np.sum(field * np.roll(field, [-s for s in k], axis=(0, 1, 2)))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.sum(field * field))


def test_auto_uses_exact_for_small_n_and_scalar_box_equals_cube():
    pos, vel, box = synthetic_flock(8, seed=4)
    a = speed_correlation(pos, vel, 8.0, method="auto")[1]
    e = speed_correlation(pos, vel, box, method="exact")[1]
    np.testing.assert_array_equal(a, e)


def test_values_argument_and_wrapping():
    pos, vel, box = synthetic_flock(8, seed=4)
    dv = speed_fluctuations(vel)
    a = speed_correlation(pos, None, box, values=dv, method="exact")[1]
    # Positions shifted by whole boxes are wrapped back: same pairs, same C.
    b = speed_correlation(pos + box * np.array([1, -2, 3]), vel, box, method="exact")[1]
    np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-14)


def test_r_max_rounds_up_to_whole_bins():
    pos, vel, box = synthetic_flock(8, seed=4)
    r, c = speed_correlation(pos, vel, box, dr=0.25, r_max=2.0, method="exact")
    assert r.size == 8 and r[-1] == pytest.approx(1.875)
    r, c = speed_correlation(pos, vel, box, dr=0.25, r_max=2.1, method="exact")
    assert r.size == 9


def test_bad_input_raises_naming_the_argument():
    pos, vel, box = synthetic_flock(4, seed=0)
    with pytest.raises(ValueError, match="pos"):
        speed_correlation(pos[:, :2], vel, box)
    with pytest.raises(ValueError, match="vel"):
        speed_correlation(pos, vel[:-1], box)
    with pytest.raises(ValueError, match="vel"):
        speed_correlation(pos, vel[:, :2], box)
    bad = vel.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="vel contains NaN"):
        speed_correlation(pos, bad, box)
    badp = pos.copy()
    badp[0, 0] = np.inf
    with pytest.raises(ValueError, match="pos contains NaN"):
        speed_correlation(badp, vel, box)
    for dr in (0.0, -0.1, float("nan")):
        with pytest.raises(ValueError, match="dr"):
            speed_correlation(pos, vel, box, dr=dr)
    with pytest.raises(ValueError, match="r_max"):
        speed_correlation(pos, vel, box, r_max=-1.0)
    with pytest.raises(ValueError, match="box"):
        speed_correlation(pos, vel, (4.0, 4.0))
    with pytest.raises(ValueError, match="box"):
        speed_correlation(pos, vel, -4.0)
    with pytest.raises(ValueError, match="method"):
        speed_correlation(pos, vel, box, method="fft")
    with pytest.raises(ValueError, match="values"):
        speed_correlation(pos, None, box, values=np.zeros(3))
    with pytest.raises(ValueError, match="grid_spacing"):
        speed_correlation(pos, vel, box, method="fast", grid_spacing=0.0)
    with pytest.raises(ValueError, match="grid_spacing"):
        speed_correlation(pos, vel, box, method="fast", grid_spacing=1e-3)
    with pytest.raises(ValueError, match="r_exact"):
        speed_correlation(pos, vel, box, method="fast", r_exact=-1.0)
    with pytest.raises(ValueError, match="n_pairs"):
        correlation_length(np.arange(3.0), np.ones(3), n_pairs=np.ones(2))
    with pytest.raises(ValueError, match="dr"):
        SpeedCorrelation(dr=0.0)


def _weak_rewiring_snapshot(side: int, steps: int):
    """A marginal-control flock after ``steps`` steps (v0 = 0.1, T = 5e-4, lam = 0.1)."""
    from flockenv.sim import SimConfig, Simulation

    cfg = SimConfig(L=side, v0=0.1, T=5e-4, J=1.0, r_c=1.2, control="marginal", lam=0.1)
    sim = Simulation(cfg, seed=0).step(steps)
    return np.array(sim.pos), np.array(sim.vel), sim.box


def _xi(pos, vel, box, method):
    return SpeedCorrelation(method=method).compute(pos, vel, box).xi


@pytest.mark.slow
def test_fast_xi_within_1_percent_on_a_simulated_flock():
    # A real snapshot (200 time units of the weak-rewiring flock, N = 4096): xi ~ 1,
    # so C(r) up to its zero (r0 ~ 4-10) carries xi, and the grid part r >= r_exact = 2
    # matters. Measured |error| 1e-4 to 3e-3 on such snapshots (N = 4096 to 262144).
    pos, vel, box = _weak_rewiring_snapshot(16, 20_000)
    xe = _xi(pos, vel, box, "exact")
    assert 0.5 < xe < 3.0
    assert abs(_xi(pos, vel, box, "fast") / xe - 1.0) < 0.01


@pytest.mark.slow
def test_auto_xi_within_1_percent_on_a_simulated_flock_n13824():
    # N = 13824 > AUTO_EXACT_MAX_N: "auto" runs the fast estimator.
    pos, vel, box = _weak_rewiring_snapshot(24, 10_000)
    assert abs(_xi(pos, vel, box, "auto") / _xi(pos, vel, box, "exact") - 1.0) < 0.01


@pytest.mark.parametrize("n, box", [(27, 3.0), (150, (16.0, 4.0, 4.0)), (200, (5.0, 6.0, 7.0))])
def test_exact_correlation_length_gives_the_general_functions_bits(n, box):
    # The env's per-geometry xi (set up once, no per-call checks) against the general
    # path it replaces there: counts of every pair, C where pairs exist, eq. (17) of the
    # bin centres with the same minimum pair count. Positions include some outside
    # [0, L) (wrapped alike) and flocks with speed correlations of both signs.
    from flockenv.observables import ExactCorrelationLength

    rng = np.random.default_rng(n)
    b = np.broadcast_to(np.asarray(box, dtype=float), (3,))
    plan = ExactCorrelationLength(n, box, dr=0.25, min_pairs=2 * n)
    lengths = []
    for trial in range(6):
        pos = rng.random((n, 3)) * b + (b if trial == 1 else 0.0)
        vel = rng.normal(size=(n, 3)) * 0.01 + np.array([0.1, 0.0, 0.0])
        if trial >= 3:  # a smooth speed field: correlated over a range of r
            vel *= 1.0 + 0.3 * np.sin(2 * np.pi * pos[:, :1] / b[0])
        edges, num, cnt = speed_correlation_counts(pos, vel, box, dr=0.25, method="exact")
        C = np.full(num.shape, np.nan)
        np.divide(num, cnt, out=C, where=cnt > 0)
        want = correlation_length(0.5 * (edges[:-1] + edges[1:]), C, cnt, 2 * n)
        got = plan.compute(pos, vel)
        np.testing.assert_array_equal(np.array(got), np.array(want))
        lengths.append(got[0])
    assert max(lengths[3:]) > 0.0  # a correlated flock measures a length: not all zeros


def test_exact_correlation_length_refuses_bad_snapshots():
    from flockenv.observables import ExactCorrelationLength

    plan = ExactCorrelationLength(10, 3.0)
    pos, vel = np.ones((10, 3)), np.ones((10, 3))
    with pytest.raises(ValueError, match=r"shape \(10, 3\)"):
        plan.compute(pos[:9], vel)
    for arr in (pos, vel):
        bad = arr.copy()
        bad[3, 1] = np.nan
        with pytest.raises(ValueError, match="NaN or inf"):
            plan.compute(bad if arr is pos else pos, bad if arr is vel else vel)
    with pytest.raises(ValueError, match="n must be an integer >= 2"):
        ExactCorrelationLength(1, 3.0)
    with pytest.raises(ValueError, match="dr must be"):
        ExactCorrelationLength(10, 3.0, dr=0.0)
