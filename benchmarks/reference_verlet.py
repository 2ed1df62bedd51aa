r"""A minimal, independent Verlet-list code of the paper's flock: the engine's yardstick.

Written for ``benchmarks/bench_reference.py`` (issue "the engine at four times an
independent reference"), not shared with :mod:`flockenv.sim`: nothing here imports the
engine. Kept small so that it is obviously correct; the only speed-ups are the ones any
careful first implementation has (a cell list to build the Verlet list, a skin so the
list is rebuilt only when a bird has moved half the skin, ``prange`` over birds).

Physics (Cavagna et al., Nat. Commun. 13, 2315 (2022), Methods), for every bird ``i``:

.. math::

    \mathbf v_i' = \mathbf v_i + \Delta t\,\Big[-J \sum_{j:\,|\mathbf r_{ij}|<r_c}
        (\mathbf v_i - \mathbf v_j) + \frac{8\lambda}{v_0^6}(v_0^2 - v_i^2)^3\,\mathbf v_i\Big]
        + \sqrt{2T\Delta t}\,\boldsymbol\zeta_i, \qquad
    \mathbf x_i' = \mathbf x_i + \Delta t\,\mathbf v_i,

periodic box, minimum image by rounding. The noise is NumPy's normal generator inside
numba (per-thread streams): a trajectory is not reproducible, which a timing does not
need; :func:`step` with ``T = 0`` is deterministic and is tested against the engine.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


@njit(cache=False)
def _cells(pos: np.ndarray, box: np.ndarray, width: float):
    # Linked cells of side >= width: (cell of every bird, head of every cell, next).
    nc = np.maximum(1, (box / width).astype(np.int64))
    n = pos.shape[0]
    cell = np.empty(n, dtype=np.int64)
    head = -np.ones(nc[0] * nc[1] * nc[2], dtype=np.int64)
    nxt = -np.ones(n, dtype=np.int64)
    for i in range(n):
        cx = min(int(pos[i, 0] / box[0] * nc[0]), nc[0] - 1)
        cy = min(int(pos[i, 1] / box[1] * nc[1]), nc[1] - 1)
        cz = min(int(pos[i, 2] / box[2] * nc[2]), nc[2] - 1)
        c = (cx * nc[1] + cy) * nc[2] + cz
        cell[i] = c
        nxt[i] = head[c]
        head[c] = i
    return nc, cell, head, nxt


@njit(cache=False)
def _min_image(d: float, length: float) -> float:
    return d - length * np.rint(d / length)


@njit(cache=False, parallel=True)
def build_list(pos: np.ndarray, box: np.ndarray, r_list: float):
    """CSR Verlet list ``(start (N + 1,), nbr)``: every ``j != i`` within ``r_list``."""
    n = pos.shape[0]
    nc, cell, head, nxt = _cells(pos, box, r_list)
    r2 = r_list * r_list
    count = np.zeros(n, dtype=np.int64)
    for fill in range(2):  # pass 0 counts, pass 1 writes
        if fill == 1:
            start = np.zeros(n + 1, dtype=np.int64)
            for i in range(n):
                start[i + 1] = start[i] + count[i]
            nbr = np.empty(start[n], dtype=np.int64)
        for i in prange(n):
            c = cell[i]
            cx, cy, cz = c // (nc[1] * nc[2]), (c // nc[2]) % nc[1], c % nc[2]
            k = 0
            # Distinct neighbour cells only (a box 1-2 cells wide would list a cell twice).
            seen = np.empty(27, dtype=np.int64)
            m = 0
            for ox in range(-1, 2):
                for oy in range(-1, 2):
                    for oz in range(-1, 2):
                        d = (((cx + ox) % nc[0]) * nc[1] + (cy + oy) % nc[1]) * nc[2] + (
                            cz + oz
                        ) % nc[2]
                        dup = False
                        for q in range(m):
                            if seen[q] == d:
                                dup = True
                        if dup:
                            continue
                        seen[m] = d
                        m += 1
                        j = head[d]
                        while j >= 0:
                            if j != i:
                                dx = _min_image(pos[j, 0] - pos[i, 0], box[0])
                                dy = _min_image(pos[j, 1] - pos[i, 1], box[1])
                                dz = _min_image(pos[j, 2] - pos[i, 2], box[2])
                                if dx * dx + dy * dy + dz * dz < r2:
                                    if fill == 1:
                                        nbr[start[i] + k] = j
                                    k += 1
                            j = nxt[j]
            count[i] = k
    return start, nbr


@njit(cache=False, parallel=True)
def step(pos, vel, pos_new, vel_new, start, nbr, box, J, r_c, v0, lam, T, dt):
    """One Euler step (module docstring) into ``pos_new``, ``vel_new``; the old arrays stay."""
    n = pos.shape[0]
    rc2 = r_c * r_c
    c = 8.0 * lam / v0**6
    amp = math.sqrt(2.0 * T * dt)
    for i in prange(n):
        sx = 0.0
        sy = 0.0
        sz = 0.0
        nn = 0
        for q in range(start[i], start[i + 1]):
            j = nbr[q]
            dx = _min_image(pos[j, 0] - pos[i, 0], box[0])
            dy = _min_image(pos[j, 1] - pos[i, 1], box[1])
            dz = _min_image(pos[j, 2] - pos[i, 2], box[2])
            if dx * dx + dy * dy + dz * dz < rc2:
                sx += vel[j, 0]
                sy += vel[j, 1]
                sz += vel[j, 2]
                nn += 1
        vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
        d = v0 * v0 - (vx * vx + vy * vy + vz * vz)
        a = c * d * d * d
        fx = -J * (nn * vx - sx) + a * vx
        fy = -J * (nn * vy - sy) + a * vy
        fz = -J * (nn * vz - sz) + a * vz
        if amp > 0.0:
            # Three scalar draws (an array per bird would allocate). numba has the legacy
            # per-thread generator only, hence the legacy call.
            fx_n = np.random.standard_normal()  # noqa: NPY002
            fy_n = np.random.standard_normal()  # noqa: NPY002
            fz_n = np.random.standard_normal()  # noqa: NPY002
        else:
            fx_n, fy_n, fz_n = 0.0, 0.0, 0.0
        vel_new[i, 0] = vx + dt * fx + amp * fx_n
        vel_new[i, 1] = vy + dt * fy + amp * fy_n
        vel_new[i, 2] = vz + dt * fz + amp * fz_n
        pos_new[i, 0] = (pos[i, 0] + dt * vx) % box[0]
        pos_new[i, 1] = (pos[i, 1] + dt * vy) % box[1]
        pos_new[i, 2] = (pos[i, 2] + dt * vz) % box[2]


@njit(cache=False)
def _moved(disp: np.ndarray, vel: np.ndarray, dt: float) -> float:
    # Accumulate each bird's displacement since the last build; the largest squared.
    best = 0.0
    for i in range(disp.shape[0]):
        disp[i, 0] += dt * vel[i, 0]
        disp[i, 1] += dt * vel[i, 1]
        disp[i, 2] += dt * vel[i, 2]
        d2 = disp[i, 0] ** 2 + disp[i, 1] ** 2 + disp[i, 2] ** 2
        best = max(best, d2)
    return best


class ReferenceFlock:
    """The reference run: state, Verlet list with a skin, steps.

    Args:
        pos, vel: ``(N, 3)`` start state (copied), positions in ``[0, box)``.
        box: the three box sides.
        J, r_c, v0, lam, T, dt: the physics (module docstring).
        skin: Verlet skin; the list (radius ``r_c + skin``) is rebuilt when a bird has
            moved more than ``skin / 2`` since the last build.
    """

    def __init__(self, pos, vel, box, *, J, r_c, v0, lam, T, dt, skin=0.4):
        self.pos = np.ascontiguousarray(pos, dtype=np.float64).copy()
        self.vel = np.ascontiguousarray(vel, dtype=np.float64).copy()
        self.box = np.asarray(box, dtype=np.float64)
        self.params = (float(J), float(r_c), float(v0), float(lam), float(T), float(dt))
        self.skin = float(skin)
        self._pos2, self._vel2 = np.empty_like(self.pos), np.empty_like(self.vel)
        self.rebuilds = 0
        self._build()

    def _build(self) -> None:
        self.start, self.nbr = build_list(self.pos, self.box, self.params[1] + self.skin)
        self.disp = np.zeros_like(self.pos)
        self.rebuilds += 1

    def run(self, steps: int) -> None:
        """``steps`` Euler steps, rebuilding the list when the skin is used up."""
        J, r_c, v0, lam, T, dt = self.params
        limit2 = (0.5 * self.skin) ** 2
        for _ in range(int(steps)):
            if _moved(self.disp, self.vel, dt) > limit2:
                self._build()  # the list of the present positions, before this step
                _moved(self.disp, self.vel, dt)
            step(self.pos, self.vel, self._pos2, self._vel2, self.start, self.nbr,
                 self.box, J, r_c, v0, lam, T, dt)  # fmt: skip
            self.pos, self._pos2 = self._pos2, self.pos
            self.vel, self._vel2 = self._vel2, self.vel
