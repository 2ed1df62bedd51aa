"""Periodic-box geometry: wrapping and minimum-image displacements.

The box is orthorhombic with side lengths ``box = (L1, L2, L3)`` (a cube has
``L1 = L2 = L3 = L``); positions live in ``[0, L_a)`` along each axis ``a``.
All functions are numba ``@njit`` kernels on float64 arrays and scalars.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def minimum_image_1d(d: float, length: float) -> float:
    """Fold one displacement component into ``[-L/2, L/2]``.

    Args:
        d: displacement component (same units as ``length``).
        length: box side along this axis.

    Returns:
        ``d - L * round(d / L)``: the shortest periodic image. Exactly ``±L/2``
        is ambiguous; ``np.rint`` rounds half to even, so either sign may result,
        which leaves the distance unchanged.
    """
    return d - length * np.rint(d / length)


@njit(cache=True, inline="always")
def fold_1d(d: float, length: float, half: float) -> float:
    """Minimum image for ``|d| < L`` (differences of wrapped positions).

    Cheaper than :func:`minimum_image_1d` (two predictable branches instead of a
    division and a rounding); the hot force loops use it.

    Args:
        d: displacement component with ``-L < d < L``.
        length: box side ``L``.
        half: ``L / 2``.
    """
    if d > half:
        return d - length
    if d < -half:
        return d + length
    return d


@njit(cache=True, inline="always")
def fold_side(x: float, length: float) -> float:
    """The only direction a difference ``x_j - x`` from a wrapped ``x`` may need folding.

    For ``x, x_j`` in ``[0, L)``, ``d = x_j - x`` lies in ``(-x, L - x)`` (and its
    rounded value too: rounding is monotone and ``-x`` is exact). If ``x < L/2``
    then ``d > -L/2``, so only ``d > L/2`` can need a fold (by ``-L``): side ``+1``.
    Otherwise ``d <= L/2``, so only ``d < -L/2`` can (by ``+L``): side ``-1``.
    """
    return 1.0 if x < 0.5 * length else -1.0


@njit(cache=True, inline="always")
def fold_1d_toward(d: float, side: float, side_length: float, half: float) -> float:
    """:func:`fold_1d` of ``d = x_j - x`` without branches, knowing ``x``'s :func:`fold_side`.

    ``d - s L [s d > L/2]`` with ``s = side`` and ``side_length = s L`` (computed
    once per bird): one comparison instead of :func:`fold_1d`'s two, exact because
    the other fold cannot occur (see :func:`fold_side`). Equal to :func:`fold_1d`
    in value (``s d`` is exact and ``d - (-L)`` rounds as ``d + L``); only a ``-0.0``
    may come back as ``+0.0``, which no squared distance sees. The candidate loops
    use it, where whether a candidate folds is a coin flip (birds near a face, and
    every bird of a small box): a branch there mispredicts unless the same flock is
    stepped again and again, which a batch of distinct flocks never does.
    """
    return d - side_length * (1.0 if side * d > half else 0.0)


@njit(cache=True)
def minimum_image(dr: np.ndarray, box: np.ndarray) -> np.ndarray:
    """Minimum-image convention for an array of displacements.

    Args:
        dr: ``(M, 3)`` float64 displacements.
        box: ``(3,)`` float64 box sides.

    Returns:
        A new ``(M, 3)`` array with every component in ``[-L_a/2, L_a/2]``.
    """
    out = np.empty_like(dr)
    for m in range(dr.shape[0]):
        for a in range(3):
            out[m, a] = minimum_image_1d(dr[m, a], box[a])
    return out


@njit(cache=True)
def wrap_into(pos: np.ndarray, box: np.ndarray) -> None:
    """Wrap positions into ``[0, L_a)`` in place.

    Args:
        pos: ``(N, 3)`` float64 positions, modified in place.
        box: ``(3,)`` float64 box sides.
    """
    for i in range(pos.shape[0]):
        for a in range(3):
            x = pos[i, a] - box[a] * np.floor(pos[i, a] / box[a])
            # floor can return L exactly for x = -tiny; keep the half-open interval.
            if x >= box[a]:
                x -= box[a]
            pos[i, a] = x
