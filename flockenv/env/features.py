r"""Local observation features from the interaction network, as numba kernels.

For every bird ``i`` with neighbours ``j`` (``n_ij = 1``: metric ``r_ij < r_c`` or
the ``n_c`` nearest), one pass accumulates

.. math::

    n_i = \sum_j n_{ij}, \qquad S_i = \sum_j n_{ij} |v_j|, \qquad
    \mathbf W_i = \sum_j n_{ij} \mathbf v_j

and turns them into the features of :mod:`flockenv.env.spaces`
(``nbr_speed = S_i / (n_i v_{0,i})``, ``speed_diff``, ``alignment =
\hat v_i \cdot \hat W_i``, ``nbr_count``). Metric neighbours come from a Verlet
list of radius ``r_c + skin`` kept by :class:`NeighbourFeatures` and rebuilt only
when some bird moved more than ``skin / 2`` relative to the flock's drift (the same
rule as the simulation core), so the per-step cost is one pass over the list,
about half a simulation step. Small flocks use an all-pairs loop instead.

Neighbour sums run in increasing ``j`` order, so the result does not depend on
the list (brute force and Verlet agree bitwise) or on the thread count.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from flockenv.env.spaces import NBR_COUNT_CAP
from flockenv.sim.neighbors import CellGeometry
from flockenv.sim.space import fold_1d, minimum_image_1d

#: Flocks up to this size use the all-pairs kernel (cheaper than keeping a list).
BRUTE_MAX_N = 128

#: Columns of the array returned by the kernels.
COLUMNS = ("nbr_speed", "speed_diff", "alignment", "nbr_count")


@njit(cache=True, inline="always")
def _finish(i, vel, speed, v0, cnt, ssum, wx, wy, wz, cap, out):
    inv_v0 = 1.0 / v0[i]
    if cnt > 0:
        mean_s = ssum / cnt
        out[i, 0] = mean_s * inv_v0
        out[i, 1] = (speed[i] - mean_s) * inv_v0
        wn = math.sqrt(wx * wx + wy * wy + wz * wz)
        if wn > 0.0 and speed[i] > 0.0:
            c = (vel[i, 0] * wx + vel[i, 1] * wy + vel[i, 2] * wz) / (wn * speed[i])
            out[i, 2] = min(1.0, max(-1.0, c))
        else:
            out[i, 2] = 0.0
    else:
        out[i, 0] = 0.0
        out[i, 1] = speed[i] * inv_v0
        out[i, 2] = 0.0
    out[i, 3] = min(cnt, cap) / cap


@njit(cache=True, parallel=True)
def local_features_csr(pos, vel, speed, v0, box, r_c2, offsets, nbrs, cap, out):
    """Local features from a CSR candidate list (parallel over birds).

    Args:
        pos, vel: ``(N, 3)`` float64 state.
        speed: ``(N,)`` float64 speeds ``|v_i|``.
        v0: ``(N,)`` float64 reference speeds.
        box: ``(3,)`` box sides.
        r_c2: squared interaction radius; candidates farther are skipped (``inf``
            for a topological table, where every entry interacts).
        offsets, nbrs: CSR candidates (rows sorted).
        cap: neighbour-count cap of the ``nbr_count`` column.
        out: ``(N, 4)`` float64 output, columns :data:`COLUMNS`.
    """
    n = pos.shape[0]
    bx, by, bz = box[0], box[1], box[2]
    hx, hy, hz = 0.5 * bx, 0.5 * by, 0.5 * bz
    for i in prange(n):
        cnt = 0
        ssum = 0.0
        wx = 0.0
        wy = 0.0
        wz = 0.0
        xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
        for k in range(offsets[i], offsets[i + 1]):
            j = nbrs[k]
            dx = fold_1d(pos[j, 0] - xi, bx, hx)
            dy = fold_1d(pos[j, 1] - yi, by, hy)
            dz = fold_1d(pos[j, 2] - zi, bz, hz)
            if dx * dx + dy * dy + dz * dz < r_c2:
                cnt += 1
                ssum += speed[j]
                wx += vel[j, 0]
                wy += vel[j, 1]
                wz += vel[j, 2]
        _finish(i, vel, speed, v0, cnt, ssum, wx, wy, wz, cap, out)


@njit(cache=True)
def local_features_brute(pos, vel, speed, v0, box, r_c2, cap, out):
    """All-pairs twin of :func:`local_features_csr` (metric neighbours, serial)."""
    n = pos.shape[0]
    for i in range(n):
        cnt = 0
        ssum = 0.0
        wx = 0.0
        wy = 0.0
        wz = 0.0
        for j in range(n):
            if j == i:
                continue
            dx = minimum_image_1d(pos[j, 0] - pos[i, 0], box[0])
            dy = minimum_image_1d(pos[j, 1] - pos[i, 1], box[1])
            dz = minimum_image_1d(pos[j, 2] - pos[i, 2], box[2])
            if dx * dx + dy * dy + dz * dz < r_c2:
                cnt += 1
                ssum += speed[j]
                wx += vel[j, 0]
                wy += vel[j, 1]
                wz += vel[j, 2]
        _finish(i, vel, speed, v0, cnt, ssum, wx, wy, wz, cap, out)


@njit(cache=True)
def track_displacement(pos, prev, box, disp):
    """Accumulate unwrapped displacements and return the largest drift-relative one.

    Args:
        pos: ``(N, 3)`` current wrapped positions.
        prev: ``(N, 3)`` positions at the previous call; overwritten with ``pos``.
        box: ``(3,)`` box sides.
        disp: ``(N, 3)`` displacement since the last list build, updated in place.

    Returns:
        ``max_i |disp_i - mean_k disp_k|^2``.
    """
    n = pos.shape[0]
    mx = 0.0
    my = 0.0
    mz = 0.0
    for i in range(n):
        # Per-call moves are tiny, so the folded difference is the true one even
        # after the flock has crossed the box many times.
        disp[i, 0] += fold_1d(pos[i, 0] - prev[i, 0], box[0], 0.5 * box[0])
        disp[i, 1] += fold_1d(pos[i, 1] - prev[i, 1], box[1], 0.5 * box[1])
        disp[i, 2] += fold_1d(pos[i, 2] - prev[i, 2], box[2], 0.5 * box[2])
        prev[i, 0] = pos[i, 0]
        prev[i, 1] = pos[i, 1]
        prev[i, 2] = pos[i, 2]
        mx += disp[i, 0]
        my += disp[i, 1]
        mz += disp[i, 2]
    mx /= n
    my /= n
    mz /= n
    best = 0.0
    for i in range(n):
        ex = disp[i, 0] - mx
        ey = disp[i, 1] - my
        ez = disp[i, 2] - mz
        best = max(best, ex * ex + ey * ey + ez * ez)
    return best


class NeighbourFeatures:
    """Computes the local-feature columns for one flock, keeping its own Verlet list.

    Args:
        box: ``(3,)`` box sides.
        r_c: metric interaction radius (ignored when ``adjacency`` is given to
            :meth:`compute`).
        skin: Verlet skin (length); the list covers ``r_c + skin``.
        n: number of birds.
    """

    def __init__(self, box: np.ndarray, r_c: float, skin: float, n: int) -> None:
        self.box = np.asarray(box, dtype=np.float64)
        self.r_c2 = float(r_c) ** 2
        self.skin = float(skin)
        self.n = int(n)
        self.brute = self.n <= BRUTE_MAX_N
        # The list radius needs 3 cells per side; small boxes fall back to brute force.
        if not self.brute and float(np.min(self.box)) < 3.0 * (r_c + skin):
            self.brute = True
        self._geom = None if self.brute else CellGeometry(self.box, r_c + skin)
        self._list: tuple[np.ndarray, np.ndarray] | None = None
        self._prev = np.zeros((self.n, 3))
        self._disp = np.zeros((self.n, 3))
        self.out = np.zeros((self.n, 4))
        self.n_rebuilds = 0

    def invalidate(self) -> None:
        """Forget the list (after a reset or a state change)."""
        self._list = None

    def compute(
        self,
        pos: np.ndarray,
        vel: np.ndarray,
        speed: np.ndarray,
        v0: np.ndarray,
        adjacency: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        """The ``(N, 4)`` local features (columns :data:`COLUMNS`) of the current state.

        Args:
            pos, vel: ``(N, 3)`` float64 state.
            speed: ``(N,)`` float64 speeds.
            v0: ``(N,)`` float64 reference speeds.
            adjacency: exact CSR network to use instead of the metric list
                (topological interactions).

        Returns:
            ``self.out`` (overwritten on the next call).
        """
        if adjacency is not None:
            offsets, nbrs = adjacency
            local_features_csr(
                pos,
                vel,
                speed,
                v0,
                self.box,
                math.inf,
                offsets,
                nbrs,
                float(NBR_COUNT_CAP),
                self.out,
            )
            return self.out
        if self.brute:
            local_features_brute(
                pos, vel, speed, v0, self.box, self.r_c2, float(NBR_COUNT_CAP), self.out
            )
            return self.out
        if self._list is None:
            self._rebuild(pos)
        elif track_displacement(pos, self._prev, self.box, self._disp) > 0.25 * self.skin**2:
            self._rebuild(pos)
        offsets, nbrs = self._list
        local_features_csr(
            pos, vel, speed, v0, self.box, self.r_c2, offsets, nbrs, float(NBR_COUNT_CAP), self.out
        )
        return self.out

    def _rebuild(self, pos: np.ndarray) -> None:
        self._list = self._geom.verlet(np.ascontiguousarray(pos))
        self._prev[:] = pos
        self._disp[:] = 0.0
        self.n_rebuilds += 1


@njit(cache=True)
def speed_summary(vel: np.ndarray, speed: np.ndarray) -> tuple[float, float]:
    """Speeds, mean speed and polarization in one pass.

    Args:
        vel: ``(N, 3)`` velocities.
        speed: ``(N,)`` output, ``|v_i|`` computed as ``sqrt(vx*vx + vy*vy + vz*vz)``,
            the engine's own expression (same rounding), so controllers acting on it
            reproduce the built-in laws exactly.

    Returns:
        ``(s, Phi)``: mean speed and ``|sum_i v_i / |v_i|| / N`` (birds at zero speed
        contribute nothing).
    """
    n = vel.shape[0]
    total = 0.0
    ux = 0.0
    uy = 0.0
    uz = 0.0
    for i in range(n):
        vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
        s = math.sqrt(vx * vx + vy * vy + vz * vz)
        speed[i] = s
        total += s
        if s > 0.0:
            ux += vx / s
            uy += vy / s
            uz += vz / s
    return total / n, math.sqrt(ux * ux + uy * uy + uz * uz) / n


@njit(cache=True)
def clip_actions(actions: np.ndarray, a_max: float, out: np.ndarray) -> int:
    """Clip ``actions`` into ``out`` (``[-a_max, a_max]``); index of the first non-finite or -1."""
    for i in range(actions.shape[0]):
        a = actions[i]
        if not math.isfinite(a):
            return i
        out[i] = min(a_max, max(-a_max, a))
    return -1
