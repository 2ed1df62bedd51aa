r"""Local observation features from the interaction network, as numba kernels.

For every bird ``i`` with neighbours ``j`` (``n_ij = 1``: metric ``r_ij < r_c`` or
the ``n_c`` nearest), one pass accumulates

.. math::

    n_i = \sum_j n_{ij}, \qquad S_i = \sum_j n_{ij} |v_j|, \qquad
    \mathbf W_i = \sum_j n_{ij} \mathbf v_j

and turns them into the features of :mod:`flockenv.env.spaces`
(``nbr_speed = S_i / (n_i v_{0,i})``, ``speed_diff``, ``alignment =
\hat v_i \cdot \hat W_i``, ``nbr_count``).

Neighbours: :meth:`NeighbourFeatures.compute` takes the simulation's neighbour list
(:attr:`flockenv.sim.Simulation.neighbours`, freud's ``neighbors=`` pattern), so the
env builds no list of its own: a Verlet list is filtered at ``r_c`` in the same
pass, a topological table is used as is, and the per-step cost is one pass over the
list, about half a simulation step. Only for a bare snapshot (no list given) does it
build one, with :func:`flockenv.sim.neighbour_list.allocate` and the same rebuild
rule (:func:`~flockenv.sim.neighbour_list.update`); small flocks then use an all-pairs
loop instead.

Neighbour sums run in increasing ``j`` order, so the result does not depend on
the list (brute force and Verlet agree bitwise) or on the thread count.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from flockenv.env.spaces import NBR_COUNT_CAP
from flockenv.sim.jit import parallel_and_serial
from flockenv.sim.neighbors import fold_axes, fold_flags, margin_radius
from flockenv.sim.neighbour_list import NeighbourList, allocate, update
from flockenv.sim.space import minimum_image_1d

#: Flocks up to this size use the all-pairs kernel when given a bare snapshot (cheaper
#: than keeping a list), and the single-threaded list kernel when given a list.
BRUTE_MAX_N = 128

#: Columns of the array returned by the kernels.
COLUMNS = ("nbr_speed", "speed_diff", "alignment", "nbr_count")


@njit(cache=True, inline="always")
def _finish(vx, vy, vz, speed_i, v0_i, cnt, ssum, wx, wy, wz, cap):
    """The four feature columns of one bird from its neighbour sums.

    Scalars only: an inlined helper taking arrays costs reference counting per bird
    when compiled single-threaded.
    """
    inv_v0 = 1.0 / v0_i
    if cnt > 0:
        mean_s = ssum / cnt
        wn = math.sqrt(wx * wx + wy * wy + wz * wz)
        if wn > 0.0 and speed_i > 0.0:
            c = (vx * wx + vy * wy + vz * wz) / (wn * speed_i)
            align = min(1.0, max(-1.0, c))
        else:
            align = 0.0
        return mean_s * inv_v0, (speed_i - mean_s) * inv_v0, align, min(cnt, cap) / cap
    return 0.0, speed_i * inv_v0, 0.0, min(cnt, cap) / cap


def local_features_csr(pos, vel, speed, v0, box, r_c2, offsets, nbrs, cap, out, sums):
    """Local features from a CSR candidate list.

    Compiled twice from this body: ``local_features_csr`` runs the birds on threads,
    ``local_features_csr_serial`` on one (small flocks); both give the same bits.

    The pass also yields the sums the next physics step needs, ``W_i`` and ``n_i``
    (the step's alignment force, :mod:`flockenv.sim.integrate`): given an ``(N, 4)``
    ``sums`` it stores ``(W_x, W_y, W_z, n_i)`` there, so the step can skip its own
    pass (``flockenv.sim.integrate.step_csr(..., sums=)``); both sum the same
    neighbours in the same order, so the step's result is bitwise unchanged.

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
        sums: ``(N, 4)`` float64 output of the raw sums, or a ``(0, 4)`` array for none.
    """
    n = pos.shape[0]
    store = sums.shape[0] == n
    bx, by, bz = box[0], box[1], box[2]
    rc = margin_radius(r_c2)  # inf for a topological table: every axis folds
    # Candidates read at the unsigned flat offset 3 j (views of C-contiguous arrays):
    # no stride multiply and no negative-index wrap per access, as in the step.
    pf = pos.ravel()
    vf = vel.ravel()
    for i in prange(n):
        cnt_f = 0.0
        ssum = 0.0
        wx = 0.0
        wy = 0.0
        wz = 0.0
        xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
        # As in the step: fold only the axes whose faces the r_c-ball crosses, and
        # accumulate branch-free (w = 0 adds exact zeros, so the sums are bitwise
        # those of the step's list pass, which the batched step takes over).
        fold_x, fold_y, fold_z = fold_flags(xi, yi, zi, bx, by, bz, rc)
        for k in range(offsets[i], offsets[i + 1]):
            ju = np.uint64(nbrs[np.uint64(k)])  # unsigned k: no wrap test
            j3 = np.uint64(3) * ju
            dx, dy, dz = fold_axes(
                pf[j3] - xi, pf[j3 + np.uint64(1)] - yi, pf[j3 + np.uint64(2)] - zi,
                fold_x, fold_y, fold_z, bx, by, bz,
            )  # fmt: skip
            w = 1.0 if dx * dx + dy * dy + dz * dz < r_c2 else 0.0
            cnt_f += w
            ssum += w * speed[ju]
            wx += w * vf[j3]
            wy += w * vf[j3 + np.uint64(1)]
            wz += w * vf[j3 + np.uint64(2)]
        cnt = int(cnt_f)  # exact: small integers are exact in float64
        if store:
            sums[i, 0] = wx
            sums[i, 1] = wy
            sums[i, 2] = wz
            sums[i, 3] = cnt
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = _finish(
            vel[i, 0], vel[i, 1], vel[i, 2], speed[i], v0[i], cnt, ssum, wx, wy, wz, cap
        )


#: The ``sums`` argument of :func:`local_features_csr` that asks for none.
NO_SUMS = np.zeros((0, 4))

local_features_csr, local_features_csr_serial = parallel_and_serial(
    local_features_csr, "local_features_csr_serial"
)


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
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = _finish(
            vel[i, 0], vel[i, 1], vel[i, 2], speed[i], v0[i], cnt, ssum, wx, wy, wz, cap
        )


class NeighbourFeatures:
    """Computes the local-feature columns for one flock from a neighbour list.

    Args:
        box: ``(3,)`` box sides.
        r_c: metric interaction radius (length); unused for a topological list.
        skin: Verlet skin (length) of the list built for bare snapshots.
        n: number of birds.

    Attributes:
        brute: whether a bare snapshot is handled by the all-pairs kernel (small
            flocks, or boxes under three list radii per side) instead of an own list.
        n_rebuilds: lists built for bare snapshots.
    """

    def __init__(self, box: np.ndarray, r_c: float, skin: float, n: int) -> None:
        self.box = np.asarray(box, dtype=np.float64)
        self.r_c = float(r_c)
        self.r_c2 = self.r_c**2
        self.skin = float(skin)
        self.n = int(n)
        self.brute = self.n <= BRUTE_MAX_N
        # The list radius needs 3 cells per side; small boxes fall back to brute force.
        if not self.brute and float(np.min(self.box)) < 3.0 * (r_c + skin):
            self.brute = True
        self._own: NeighbourList | None = None
        self.out = np.zeros((self.n, 4))
        self.n_rebuilds = 0

    def invalidate(self) -> None:
        """Forget the own list (after a reset or a state change)."""
        self._own = None

    def compute(
        self,
        pos: np.ndarray,
        vel: np.ndarray,
        speed: np.ndarray,
        v0: np.ndarray,
        neighbours: NeighbourList | None = None,
    ) -> np.ndarray:
        """The ``(N, 4)`` local features (columns :data:`COLUMNS`) of the current state.

        Args:
            pos, vel: ``(N, 3)`` float64 state.
            speed: ``(N,)`` float64 speeds.
            v0: ``(N,)`` float64 reference speeds.
            neighbours: a list current for ``pos``, e.g. ``Simulation.neighbours``:
                a topological table gives ``n_ij`` directly; a metric list (Verlet or
                exact) must reach ``r_c`` and is filtered at ``r_c``. ``None``: a bare
                snapshot, for which this object keeps its own list.

        Returns:
            ``self.out`` (overwritten on the next call).

        Raises:
            ValueError: the list has another number of birds or does not reach ``r_c``.
        """
        cap = float(NBR_COUNT_CAP)
        if neighbours is not None:
            if neighbours.n != self.n:
                raise ValueError(f"neighbours: list of {neighbours.n} birds, features of {self.n}")
            if neighbours.kind == "topological":
                r2 = math.inf  # every table entry interacts
            elif neighbours.r_list >= self.r_c:
                r2 = self.r_c2
            else:
                raise ValueError(
                    f"neighbours: the list covers r < {neighbours.r_list:g}, "
                    f"the features need r_c = {self.r_c:g}"
                )
            # Threads cost more than the pass for small flocks; same bits either way.
            kernel = local_features_csr_serial if self.n <= BRUTE_MAX_N else local_features_csr
            off, idx = neighbours.offsets, neighbours.indices
            kernel(pos, vel, speed, v0, self.box, r2, off, idx, cap, self.out, NO_SUMS)
            return self.out
        if self.brute:
            local_features_brute(pos, vel, speed, v0, self.box, self.r_c2, cap, self.out)
            return self.out
        # Bare snapshot: the shared list machinery, drift measured against the mean.
        if self._own is None:
            self._own = allocate(pos, self.box, kind="verlet", r_c=self.r_c, skin=self.skin)
            self.n_rebuilds += 1
        else:
            new = update(self._own, pos)
            if new is not self._own:
                self._own = new
                self.n_rebuilds += 1
        off, idx = self._own.offsets, self._own.indices
        local_features_csr(
            pos, vel, speed, v0, self.box, self.r_c2, off, idx, cap, self.out, NO_SUMS
        )
        return self.out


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
