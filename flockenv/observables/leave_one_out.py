r"""Leave-one-out speed correlation length: ``xi`` of the flock without bird ``i``, all ``i``.

The counterfactual is **removal**: bird ``i`` is taken out, the others keep their
positions and velocities (same box, same bins). Its speed fluctuations are then
taken about the mean of the ``N - 1`` remaining speeds,
``dv'_j = |v_j| - s_{-i} = dv_j + eps_i`` with ``eps_i = dv_i / (N - 1)``, and eq. (15)
over the remaining ordered pairs of bin ``b`` is

.. math::

    C'_{ib} = \frac{A_b - 2\,dv_i\,q_{ib} + 2\varepsilon_i (T_b - p_{ib}\,dv_i - q_{ib})
                    + \varepsilon_i^2 (P_b - 2 p_{ib})}{P_b - 2 p_{ib}}

with the full-flock sums ``A_b = sum dv_j dv_k``, ``P_b`` (pair count) and
``T_b = sum dv_j`` over the ordered pairs ``(j, k)`` of bin ``b``, and the per-bird
partner count ``p_ib`` and partner sum ``q_ib = sum_{k in b} dv_k``, all gathered in
one O(N^2) pair pass (O(N B) memory). ``xi'_i`` is then eq. (17) of ``C'_i`` with the
rules of :func:`~flockenv.observables.correlation.correlation_length` (bins with
fewer than ``min_pairs_loo`` pairs dropped).

Smoothness: ``correlation_length`` puts ``r0`` where the line through the last
positive and the first non-positive bin sample crosses zero, and integrates the
piecewise-linear ``C`` exactly, so ``xi`` (and ``xi'_i``) is a continuous function
of the velocities -- piecewise smooth -- as long as the set of valid bins and the
index of the first non-positive sample do not change. It jumps where a bin crosses
the ``min_pairs`` threshold (positions only: counts do not depend on velocities),
where the first valid sample changes sign (``xi`` drops to 0), and it has a kink
where the first non-positive sample moves to another bin (``r0`` passes a bin
centre). A difference reward built on it inherits these properties.

:func:`leave_one_out_xi_bruteforce` is the definition (C(r) recomputed from scratch
for every removed bird); tests check that the two agree.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from flockenv.observables import _loo_kernels as _k
from flockenv.observables.correlation import (
    MIN_PAIRS,
    _as_box,
    _as_positions,
    _bins,
    _check_bins,
    _serial_pairs,
    correlation_length,
    speed_correlation_counts,
    speed_fluctuations,
)

__all__ = ["LeaveOneOutXi", "leave_one_out_xi", "leave_one_out_xi_bruteforce"]


class LeaveOneOutXi(NamedTuple):
    """Full-flock and leave-one-out correlation lengths of one snapshot.

    Attributes:
        r: ``(B,)`` bin centres (length).
        numerator: ``(B,)`` ``A_b``, the eq. (15) numerator over ordered pairs (speed^2).
        n_pairs: ``(B,)`` int64 ordered-pair counts ``P_b``.
        xi: eq. (17) of the whole flock (length; NaN without valid bins).
        r0: its first zero (NaN if none).
        xi_loo: ``(N,)`` ``xi`` of the flock without bird ``i`` (length).
        r0_loo: ``(N,)`` its first zero.
    """

    r: np.ndarray
    numerator: np.ndarray
    n_pairs: np.ndarray
    xi: float
    r0: float
    xi_loo: np.ndarray
    r0_loo: np.ndarray


def _xi(r: np.ndarray, num: np.ndarray, cnt: np.ndarray, min_pairs: int) -> tuple[float, float]:
    C = np.full(num.shape, np.nan)
    np.divide(num, cnt, out=C, where=cnt > 0)
    return correlation_length(r, C, cnt, min_pairs)


def leave_one_out_xi(
    pos: np.ndarray,
    vel: np.ndarray | None,
    box: np.ndarray | float,
    dr: float = 0.25,
    min_pairs: int = MIN_PAIRS,
    min_pairs_loo: int | None = None,
    *,
    values: np.ndarray | None = None,
) -> LeaveOneOutXi:
    """``xi`` of the flock and of every flock-without-one-bird, exactly (all pairs).

    Args:
        pos: ``(N, 3)`` positions (length), ``N >= 2``.
        vel: ``(N, 3)`` velocities (ignored when ``values`` is given).
        box: ``(3,)`` box sides or a scalar (cube).
        dr: bin width (length), > 0; the bins cover all pairs.
        min_pairs: pair threshold of the full flock (see ``correlation_length``).
        min_pairs_loo: pair threshold of the ``N - 1`` bird flocks (default ``min_pairs``).
        values: precomputed ``(N,)`` fluctuations ``dv_i`` (zero mean), used as given.

    Returns:
        A :class:`LeaveOneOutXi`.
    """
    b = _as_box(box)
    p = _as_positions(pos, b)
    if p.shape[0] < 2:
        raise ValueError(f"leave_one_out_xi needs N >= 2 birds, got {p.shape[0]}")
    if values is None:
        if vel is None:
            raise ValueError("vel is required when values is not given")
        values = speed_fluctuations(vel, p.shape[0])
    w = np.ascontiguousarray(values, dtype=np.float64)
    if w.shape != (p.shape[0],):
        raise ValueError(f"values must have shape ({p.shape[0]},), got {w.shape}")
    _check_bins(dr, None)
    edges, r_hi2 = _bins(b, float(dr), None)
    nbins = edges.size - 1
    serial = _serial_pairs(p.shape[0])  # same bits either way
    pp, qq = (_k.partner_sums_serial if serial else _k.partner_sums)(
        p, w, b, 1.0 / float(dr), nbins, r_hi2
    )
    a, pc, t = _k.bin_totals(pp, qq, w)
    r = 0.5 * (edges[:-1] + edges[1:])
    xi, r0 = _xi(r, a, pc, int(min_pairs))
    mp = int(min_pairs if min_pairs_loo is None else min_pairs_loo)
    xi_loo, r0_loo = (_k.loo_xi_serial if serial else _k.loo_xi)(r, a, pc, t, pp, qq, w, mp)
    return LeaveOneOutXi(r, a, pc, float(xi), float(r0), xi_loo, r0_loo)


def leave_one_out_xi_bruteforce(
    pos: np.ndarray,
    vel: np.ndarray,
    box: np.ndarray | float,
    dr: float = 0.25,
    min_pairs_loo: int = MIN_PAIRS,
) -> tuple[np.ndarray, np.ndarray]:
    """The definition: for each ``i``, eq. (15)-(17) of the flock without bird ``i``.

    O(N^3); for tests. The fluctuations of the ``N - 1`` birds are taken about their
    own mean (:func:`~flockenv.observables.correlation.speed_fluctuations`).

    Returns:
        ``(xi_loo (N,), r0_loo (N,))`` (length).
    """
    pos = np.asarray(pos, dtype=np.float64)
    vel = np.asarray(vel, dtype=np.float64)
    n = pos.shape[0]
    xi = np.empty(n)
    r0 = np.empty(n)
    keep = np.ones(n, dtype=bool)
    for i in range(n):
        keep[i] = False
        edges, num, cnt = speed_correlation_counts(pos[keep], vel[keep], box, dr=dr, method="exact")
        keep[i] = True
        xi[i], r0[i] = _xi(0.5 * (edges[:-1] + edges[1:]), num, cnt, int(min_pairs_loo))
    return xi, r0
