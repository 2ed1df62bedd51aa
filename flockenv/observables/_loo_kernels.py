r"""Numba kernels behind :mod:`flockenv.observables.leave_one_out`.

One pair pass gathers, for every bird ``i`` and distance bin ``b`` (width ``dr``,
from ``r = 0``), its partner count ``p_ib = #{j != i : r_ij in b}`` and the sum of
its partners' fluctuations ``q_ib = sum_{j != i, r_ij in b} w_j``. From them the
full-flock sums of eq. (15) over ORDERED pairs follow exactly,

.. math::

    P_b = \sum_i p_{ib},\qquad T_b = \sum_i q_{ib},\qquad A_b = \sum_i w_i\,q_{ib},

and so does the correlation function of the flock without bird ``i``
(:func:`loo_xi`). Binning uses :func:`~flockenv.observables._correlation_kernels.fold`
and :func:`~flockenv.observables._correlation_kernels.bin_index`, the functions of
the all-pairs estimator, so ``P_b`` equals its pair counts bit for bit.

Determinism: the pair pass runs over rows ``i`` in a ``prange``; row ``i`` writes
only ``p[i]`` and ``q[i]``, visiting ``j = 0 .. N-1`` in order (no races, and the
result is bitwise identical for any number of threads). Each ordered pair is
visited, i.e. every distance is computed twice: twice the pair work of the
triangular all-pairs histogram, in exchange for the per-bird rows without races.
Measured (``benchmarks/bench_credit.py``, idle 2-core machine, whole xi refresh
with this pass against the env's team refresh): N = 4096: 62-68 ms against 34-37 ms
on two threads (1.8x), 94-119 ms against 64-71 ms on one; N = 512: 1.3-1.5 ms
against 0.7-0.9 ms. A triangular pass with round-robin tiles (each unordered pair
once, disjoint rows per round) matched the all-pairs histogram on one thread but
degraded badly on two busy cores (a barrier per round), so the per-row pass is used.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from flockenv.observables._correlation_kernels import bin_index, fold
from flockenv.sim.jit import parallel_and_serial


def partner_sums(
    pos: np.ndarray, w: np.ndarray, box: np.ndarray, inv_dr: float, nbins: int, r_hi2: float
) -> tuple[np.ndarray, np.ndarray]:
    """Per-bird, per-bin partner counts ``p_ib`` and partner sums ``q_ib = sum_j w_j``.

    Args:
        pos: ``(N, 3)`` float64 positions in ``[0, L_a)`` (length).
        w: ``(N,)`` float64 values (``delta v_i``, speed).
        box: ``(3,)`` float64 box sides (length).
        inv_dr: ``1 / dr`` (1/length).
        nbins: number of bins.
        r_hi2: squared upper limit (``inf``: every pair, the overflow in the last bin).

    Returns:
        ``(p (N, nbins) int64, q (N, nbins) float64)`` over the partners ``j != i``.
    """
    n = pos.shape[0]
    p = np.zeros((n, nbins), dtype=np.int64)
    q = np.zeros((n, nbins))
    lx, ly, lz = box[0], box[1], box[2]
    hx, hy, hz = 0.5 * lx, 0.5 * ly, 0.5 * lz
    for i in prange(n):
        xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
        for j in range(n):
            if j == i:
                continue
            dx = fold(pos[j, 0] - xi, lx, hx)
            dy = fold(pos[j, 1] - yi, ly, hy)
            dz = fold(pos[j, 2] - zi, lz, hz)
            b = bin_index(dx * dx + dy * dy + dz * dz, inv_dr, nbins, r_hi2)
            if b >= 0:
                p[i, b] += 1
                q[i, b] += w[j]
    return p, q


# Small flocks take the single-threaded compilations (same rows, same bits; see
# correlation.SERIAL_MAX_N).
partner_sums, partner_sums_serial = parallel_and_serial(partner_sums, "partner_sums_serial")


@njit(cache=True)
def bin_totals(
    p: np.ndarray, q: np.ndarray, w: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Full-flock ordered-pair sums ``(A_b, P_b, T_b)`` from the per-bird rows (row order)."""
    n, nb = p.shape
    a = np.zeros(nb)
    pc = np.zeros(nb, dtype=np.int64)
    t = np.zeros(nb)
    for i in range(n):
        wi = w[i]
        for b in range(nb):
            a[b] += wi * q[i, b]
            pc[b] += p[i, b]
            t[b] += q[i, b]
    return a, pc, t


@njit(cache=True)
def xi_of_samples(rr: np.ndarray, cc: np.ndarray, m: int) -> tuple[float, float]:
    """Eq. (17) on the first ``m`` valid samples: the twin of ``correlation_length``.

    Same rules as :func:`flockenv.observables.correlation.correlation_length` after
    its sample selection (constant extension to ``r = 0``, linear ``r0`` between the
    last positive and the first non-positive sample, exact integrals of the
    piecewise-linear ``C``); ``rr`` and ``cc`` are overwritten at index ``k``.

    Returns:
        ``(xi, r0)`` (length); ``(nan, nan)`` without samples, ``(0, 0)`` when the
        first sample is ``<= 0``, ``r0 = nan`` when ``C`` never reaches zero.
    """
    if m == 0:
        return math.nan, math.nan
    if cc[0] <= 0.0:
        return 0.0, 0.0
    r0 = math.nan
    for k in range(1, m):
        if cc[k] <= 0.0:
            ra, ca, rb, cb = rr[k - 1], cc[k - 1], rr[k], cc[k]
            r0 = ra + ca * (rb - ra) / (ca - cb)
            rr[k] = r0
            cc[k] = 0.0
            m = k + 1
            break
    den = 0.0
    num = 0.0
    n_points = m
    if rr[0] > 0.0:
        # Constant extension [0, r_first] (a = 0, b = r_first, C_a = C_b = cc[0]).
        b0 = rr[0]
        den += b0 * (cc[0] + cc[0])
        num += b0 * (b0 * cc[0] + 2.0 * b0 * cc[0])
        n_points += 1
    if n_points == 1:
        return 0.0, r0
    for k in range(m - 1):
        a, b = rr[k], rr[k + 1]
        ca, cb = cc[k], cc[k + 1]
        width = b - a
        den += width * (ca + cb)
        num += width * ((2.0 * a + b) * ca + (a + 2.0 * b) * cb)
    return (num / 6.0) / (den / 2.0), r0


def loo_xi(
    r: np.ndarray,
    a: np.ndarray,
    pc: np.ndarray,
    t: np.ndarray,
    p: np.ndarray,
    q: np.ndarray,
    w: np.ndarray,
    min_pairs: int,
) -> tuple[np.ndarray, np.ndarray]:
    r"""Eq. (17) ``xi`` and ``r0`` of the flock without bird ``i``, for every ``i``.

    Removing bird ``i`` shifts the mean speed, so the others' fluctuations become
    ``w'_j = w_j + eps_i`` with ``eps_i = w_i / (N - 1)``; summing over the ordered
    pairs of bin ``b`` that avoid ``i``:

    .. math::

        A'_{ib} = A_b - 2 w_i q_{ib} + 2\varepsilon_i (T_b - p_{ib} w_i - q_{ib})
                  + \varepsilon_i^2 P'_{ib},\qquad P'_{ib} = P_b - 2 p_{ib},

    and ``C'_ib = A'_ib / P'_ib`` on the bins with ``P'_ib >= min_pairs`` (and > 0).

    Args:
        r: ``(B,)`` bin centres (length).
        a, pc, t: ``(B,)`` full sums ``A_b`` (speed^2), ``P_b``, ``T_b`` (speed).
        p, q: ``(N, B)`` partner counts and partner sums (speed).
        w: ``(N,)`` full-flock fluctuations (speed).
        min_pairs: the pair threshold of the ``N - 1`` bird flock.

    Returns:
        ``(xi (N,), r0 (N,))`` (length), NaN where :func:`xi_of_samples` gives NaN.
    """
    n, nb = p.shape
    xi = np.empty(n)
    r0 = np.empty(n)
    inv = 1.0 / (n - 1)
    for i in prange(n):
        rr = np.empty(nb)
        cc = np.empty(nb)
        wi = w[i]
        eps = wi * inv
        m = 0
        for b in range(nb):
            cnt = pc[b] - 2 * p[i, b]
            if cnt > 0 and cnt >= min_pairs:
                qb = q[i, b]
                num = (
                    a[b] - 2.0 * wi * qb + 2.0 * eps * (t[b] - p[i, b] * wi - qb) + eps * eps * cnt
                )
                rr[m] = r[b]
                cc[m] = num / cnt
                m += 1
        x, z = xi_of_samples(rr, cc, m)
        xi[i] = x
        r0[i] = z
    return xi, r0


loo_xi, loo_xi_serial = parallel_and_serial(loo_xi, "loo_xi_serial")
