"""Neighbour-list builders: metric Verlet lists (CSR) and topological ``n_c``-nearest tables.

These are the kernels; the list a run keeps, with its rebuild rule, is the
:class:`~flockenv.sim.neighbour_list.NeighbourList` that :class:`~flockenv.sim.Simulation`
owns and lends to the env and the observables. The cell-list builders are written
once and compiled multi- and single-threaded (:mod:`flockenv.sim.jit`).

All lists are returned with each bird's neighbours sorted by index. The force
kernels sum neighbour velocities in that order, so the floating-point result
does not depend on when a Verlet list was built, on the cell layout, or on the
thread count: the fast paths and their brute-force twins agree bitwise.

Rows of birds far enough from the box faces (:func:`interior_ball`) compare raw
coordinate differences instead of minimum images: the same pairs, without a
division and a rounding per candidate.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from flockenv.sim.cells import (
    build_cell_list,
    cell_grid,
    cell_sorted_coordinates,
    neighbour_cell_table,
)
from flockenv.sim.jit import parallel_and_serial
from flockenv.sim.space import fold_1d, fold_1d_toward, fold_side, minimum_image_1d


@njit(cache=True, inline="always")
def _dist2s(dx: float, dy: float, dz: float, bx: float, by: float, bz: float) -> float:
    """Squared minimum-image length of the raw difference ``(dx, dy, dz)``."""
    dx = minimum_image_1d(dx, bx)
    dy = minimum_image_1d(dy, by)
    dz = minimum_image_1d(dz, bz)
    return dx * dx + dy * dy + dz * dz


@njit(cache=True, inline="always")
def _dist2(pos: np.ndarray, i: int, j: int, box: np.ndarray) -> float:
    # The form for loops that are not hot (an inlined helper with array arguments
    # costs reference counting per call in single-threaded compilations).
    return _dist2s(
        pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], pos[j, 2] - pos[i, 2],
        box[0], box[1], box[2],
    )  # fmt: skip


@njit(cache=True, inline="always")
def margin_radius(r2):
    """The radius of squared ``r2`` with the relative margin 1e-9 of :func:`interior_ball`."""
    return math.sqrt(r2) * (1.0 + 1e-9) + 1e-12


@njit(cache=True, inline="always")
def fold_flags(x, y, z, bx, by, bz, r):
    """Along which axes the ball of radius ``r`` (a :func:`margin_radius`) crosses a face.

    Per axis ``0.0`` where the ball stays inside (no candidate needs a fold there),
    else the bird's :func:`~flockenv.sim.space.fold_side` (``+1.0`` or ``-1.0``), the
    one direction a fold can take. All zeros is :func:`interior_ball`; the flags
    feed :func:`fold_axes`.
    """
    return (
        0.0 if x >= r and x + r <= bx else fold_side(x, bx),
        0.0 if y >= r and y + r <= by else fold_side(y, by),
        0.0 if z >= r and z + r <= bz else fold_side(z, bz),
    )


@njit(cache=True, inline="always")
def fold_axes(dx, dy, dz, fold_x, fold_y, fold_z, bx, by, bz):
    """Minimum image of a difference of wrapped positions along the flagged axes only.

    An axis along which a bird's ball (radius :func:`margin_radius`) crosses no face
    needs no fold: the raw difference is the minimum image of every neighbour within
    the radius there, and a farther one stays farther. The flags (:func:`fold_flags`)
    are per bird (a predictable branch); the fold itself is
    :func:`~flockenv.sim.space.fold_1d_toward` (per candidate, one comparison). Equal
    in value to the minimum image, so every squared distance is bitwise the same.
    """
    if fold_x != 0.0:
        dx = fold_1d_toward(dx, fold_x, fold_x * bx, 0.5 * bx)
    if fold_y != 0.0:
        dy = fold_1d_toward(dy, fold_y, fold_y * by, 0.5 * by)
    if fold_z != 0.0:
        dz = fold_1d_toward(dz, fold_z, fold_z * bz, 0.5 * bz)
    return dx, dy, dz


@njit(cache=True, inline="always")
def interior_ball(x, y, z, bx, by, bz, r2):
    """Whether the ball of squared radius ``r2`` around ``(x, y, z)`` lies inside the box.

    With a relative margin of 1e-9, so that rounding in the coordinate differences
    cannot matter; false for ``r2 = inf`` (topological tables) and for boxes
    narrower than ``2 r``.
    """
    r = margin_radius(r2)
    return x >= r and y >= r and z >= r and x + r <= bx and y + r <= by and z + r <= bz


#: Cost of one Verlet-list build per bird, in units of one step's pass over the list
#: (both scale with the list's volume): what :func:`next_skin` trades against a longer
#: list. The ratio measured on 2 cores (before the all-pairs builds of small boxes,
#: which halved theirs): 2-4 at N = 27-64, 11-12 at N = 32768 (builds cost more per
#: bird in large flocks). 12, above the small-flock ratio, is what put the rule's skin
#: at the best fixed skin of every case timed (batches of N = 27 and 64, N = 32768
#: after a lattice start and 3000 steps later): the model is calibrated, not derived.
SKIN_BUILD_COST = 12.0

#: The smallest skin :func:`next_skin` picks, as a fraction of the largest.
SKIN_MIN_FRACTION = 1.0 / 16.0


@njit(cache=True)
def next_skin(skin: float, lifetime: int, skin_max: float, r_c: float) -> float:
    r"""Skin of the next Verlet build, from how long the list of skin ``skin`` lasted.

    A list of skin :math:`s` is rebuilt once some bird drifted :math:`s/2` relative to
    the flock, after ``lifetime`` :math:`\tau` steps: a drift rate
    :math:`u = s / (2\tau)` per step. Taking the drift as ballistic (measured: the
    lifetime grows about linearly with the skin), a list of skin :math:`s'` lasts
    :math:`s' / (2u)` steps, and per bird and step a list pass and a build amortised
    over its lifetime cost, in units of a list pass, about

    .. math::

        h(s') = (r_c + s')^3 \left(1 + \kappa\,\frac{2u}{s'}\right), \qquad
        \kappa = \mathtt{SKIN\_BUILD\_COST},

    the list's volume (its candidates) times one plus the build share. Its minimum,
    :math:`3 s'^2 + 4\kappa u s' - 2\kappa u r_c = 0`, is

    .. math::

        s' = \frac{\sqrt{16\kappa^2u^2 + 24\kappa u r_c} - 4\kappa u}{6}
        \in (0, r_c / 2),

    clipped to ``[skin_max * SKIN_MIN_FRACTION, skin_max]`` and to at least
    :math:`4u` (a list lasting two steps). Slow drift gives a thin skin (few
    candidates, rare builds), fast drift a thick one. Any skin gives the same
    trajectory (a Verlet list of any skin holds every interacting pair); only the
    cost changes. Deterministic: a function of the run's state, not of timings.

    Args:
        skin: skin of the list that expired (length).
        lifetime: steps it was used for (``<= 0``: unknown; ``skin_max`` is returned).
        skin_max: the largest skin (the config's ``skin``; length).
        r_c: interaction radius (length).
    """
    if lifetime <= 0:
        return skin_max
    u = 0.5 * skin / lifetime
    ku = SKIN_BUILD_COST * u
    s = (math.sqrt(16.0 * ku * ku + 24.0 * ku * r_c) - 4.0 * ku) / 6.0
    return min(max(s, 4.0 * u, skin_max * SKIN_MIN_FRACTION), skin_max)


#: :func:`verlet_list_cells` sorts rows of up to this many candidates by rank (O(m^2),
#: vectorised), longer ones by insertion.
RANK_SORT_MAX = 64


@njit(cache=True, inline="always")
def _insertion_sort(a: np.ndarray, lo: int, hi: int) -> None:
    for k in range(lo + 1, hi):
        x = a[k]
        m = k - 1
        while m >= lo and a[m] > x:
            a[m + 1] = a[m]
            m -= 1
        a[m + 1] = x


@njit(cache=True)
def _verlet_all_pairs(pos: np.ndarray, box: np.ndarray, r2: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`verlet_list_cells` where every cell neighbours every cell: all pairs in order.

    The cell scan would test every pair anyway (boxes under about three list radii a
    side, the flocks of RL and the law search). Testing them in index order gives
    sorted rows with no binning and no sort: 3 us per build at N = 27 and 7 us at
    N = 64, against 6.5 and 21.6 us for the cell scan. Folds are
    :func:`~flockenv.sim.space.fold_1d_toward` on every axis, equal in value to the
    minimum image, so the kept pairs are the cell scan's.
    """
    n = pos.shape[0]
    bx, by, bz = box[0], box[1], box[2]
    hx, hy, hz = 0.5 * bx, 0.5 * by, 0.5 * bz
    # Each row in two passes: the pair test over contiguous coordinates, which has no
    # loop-carried dependence and vectorises, then the compaction, whose store index
    # depends on the previous candidate. Fused, the test could not vectorise: the
    # build took 2.2x as long (N = 64).
    xs = np.ascontiguousarray(pos[:, 0])
    ys = np.ascontiguousarray(pos[:, 1])
    zs = np.ascontiguousarray(pos[:, 2])
    near = np.empty(n, dtype=np.int64)
    buf = np.empty((n, max(n, 1)), dtype=np.int32)  # k <= n - 1 at every write
    counts = np.zeros(n + 1, dtype=np.int64)
    for i in range(n):
        xi, yi, zi = xs[i], ys[i], zs[i]
        sx, sy, sz = fold_side(xi, bx), fold_side(yi, by), fold_side(zi, bz)
        lx, ly, lz = sx * bx, sy * by, sz * bz
        for j in range(n):
            dx = fold_1d_toward(xs[j] - xi, sx, lx, hx)
            dy = fold_1d_toward(ys[j] - yi, sy, ly, hy)
            dz = fold_1d_toward(zs[j] - zi, sz, lz, hz)
            near[j] = 1 if dx * dx + dy * dy + dz * dz < r2 else 0
        near[i] = 0
        k = 0
        for j in range(n):
            buf[i, k] = j
            k += near[j]
        counts[i + 1] = k
    offsets = np.cumsum(counts)
    nbrs = np.empty(offsets[n], dtype=np.int64)
    for i in range(n):
        o = offsets[i]
        for q in range(counts[i + 1]):
            nbrs[o + q] = buf[i, q]
    return offsets, nbrs


def verlet_list_cells(
    pos: np.ndarray,
    box: np.ndarray,
    ncell: np.ndarray,
    table: np.ndarray,
    tcount: np.ndarray,
    r_list: float,
) -> tuple[np.ndarray, np.ndarray]:
    """All pairs closer than ``r_list``, as a CSR list built with a cell list.

    One pass over the cells (cell by cell, on cell-sorted coordinates) fills a
    per-bird buffer of fixed capacity (64, doubled and repeated if a bird has more
    candidates), then rows are compacted into CSR and sorted (by rank, up to
    :data:`RANK_SORT_MAX` entries): about half the work of a count-then-fill build.
    Where every cell is adjacent to every cell (boxes under about three list radii a
    side), it tests all pairs in index order instead (:func:`_verlet_all_pairs`):
    the same list, with no binning or sorting.

    This one body is compiled twice (:mod:`flockenv.sim.jit`): ``verlet_list_cells``
    runs the rows on threads, ``verlet_list_cells_serial`` on one (small flocks,
    where starting threads costs more than the build); their outputs are equal.

    Args:
        pos: ``(N, 3)`` positions in the box.
        box: ``(3,)`` box sides.
        ncell: ``(3,)`` cells per axis, each side ``>= r_list``.
        table: ``(n_cells, 27)`` neighbour-cell table (:func:`neighbour_cell_table`).
        tcount: ``(n_cells,)`` valid entries per table row.
        r_list: list radius (``r_c + skin`` for a Verlet list).

    Returns:
        ``(offsets, nbrs)``: the neighbours of ``i`` are
        ``nbrs[offsets[i]:offsets[i + 1]]``, sorted increasingly, ``i`` excluded.
    """
    n = pos.shape[0]
    r2 = r_list * r_list
    if tcount.shape[0] > 0 and tcount.min() == tcount.shape[0]:  # every cell is adjacent
        return _verlet_all_pairs(pos, box, r2)
    _, cell_start, cell_particles = build_cell_list(pos, box, ncell)
    n_cells = cell_start.shape[0] - 1
    # Cell-sorted copies of the coordinates: the scan below goes cell by cell, so the
    # birds of one cell (which share their 27 neighbour cells) are scanned in a row
    # and every candidate cell is a contiguous run of memory (~10 % per build).
    xs, ys, zs = cell_sorted_coordinates(pos, cell_particles)
    counts = np.zeros(n + 1, dtype=np.int64)
    cap = 64
    bx, by, bz = box[0], box[1], box[2]
    r = margin_radius(r2)
    # The row scan is written out here, not in a helper taking arrays (reference
    # counting per bird in the single-threaded compilation).
    while True:
        # Row i keeps up to cap entries; column cap is a scratch slot: every candidate
        # is written at min(k, cap) and kept by advancing k (branch-free).
        buf = np.empty((n, cap + 1), dtype=np.int32)
        n_over = 0
        for c in prange(n_cells):
            for qi in range(cell_start[c], cell_start[c + 1]):
                i = cell_particles[qi]
                xi, yi, zi = xs[qi], ys[qi], zs[qi]
                k = 0
                # Raw differences are the minimum images of every pair within the
                # radius along the axes where the ball does not cross a face (see
                # interior_ball): the same list as with the minimum image everywhere.
                fold_x, fold_y, fold_z = fold_flags(xi, yi, zi, bx, by, bz, r)
                for t in range(tcount[c]):
                    o = table[c, t]
                    for qs in range(cell_start[o], cell_start[o + 1]):
                        q = np.uint64(qs)  # unsigned: no negative-index wrap per read
                        dx, dy, dz = fold_axes(
                            xs[q] - xi, ys[q] - yi, zs[q] - zi,
                            fold_x, fold_y, fold_z, bx, by, bz,
                        )  # fmt: skip
                        keep = (dx * dx + dy * dy + dz * dz < r2) & (qs != qi)
                        buf[i, min(k, cap)] = cell_particles[q]
                        k += keep
                counts[i + 1] = k
                if k > cap:
                    n_over += 1
        if n_over == 0:
            break
        cap *= 2
    offsets = np.cumsum(counts)
    nbrs = np.empty(offsets[n], dtype=np.int64)
    for i in prange(n):
        o = offsets[i]
        m = counts[i + 1]
        if m <= RANK_SORT_MAX:
            # Sorted by rank: entry a goes to the number of entries before it in
            # (index, position) order. O(m^2) but branch-free and vectorised: ~4x
            # faster than an insertion sort on rows of ~20 (its inner loop exits at
            # an unpredictable point). The position tie-break keeps it a
            # permutation even if a row held an index twice (it cannot).
            for a in range(m):
                x = buf[i, a]
                rank = 0
                for b in range(m):
                    y = buf[i, b]
                    rank += (y < x) | ((y == x) & (b < a))
                nbrs[o + rank] = x
        else:
            for q in range(m):
                nbrs[o + q] = buf[i, q]
            _insertion_sort(nbrs, o, o + m)
    return offsets, nbrs


verlet_list_cells, verlet_list_cells_serial = parallel_and_serial(
    verlet_list_cells, "verlet_list_cells_serial"
)


@njit(cache=True)
def verlet_list_brute(
    pos: np.ndarray, box: np.ndarray, r_list: float
) -> tuple[np.ndarray, np.ndarray]:
    """Brute-force O(N^2) twin of :func:`verlet_list_cells` (same output format)."""
    n = pos.shape[0]
    r2 = r_list * r_list
    counts = np.zeros(n + 1, dtype=np.int64)
    for i in range(n):
        for j in range(n):
            if j != i and _dist2(pos, i, j, box) < r2:
                counts[i + 1] += 1
    offsets = np.cumsum(counts)
    nbrs = np.empty(offsets[n], dtype=np.int64)
    for i in range(n):
        k = offsets[i]
        for j in range(n):
            if j != i and _dist2(pos, i, j, box) < r2:
                nbrs[k] = j
                k += 1
    return offsets, nbrs


@njit(cache=True, inline="always")
def _before(d2a: float, ja: int, d2b: float, jb: int) -> bool:
    # Strict order on (distance, index): ties broken by the smaller index, so the
    # selection is unique and the fast and brute paths pick the same set.
    return d2a < d2b or (d2a == d2b and ja < jb)


def topological_neighbours_cells(
    pos: np.ndarray, box: np.ndarray, n_c: int, ncell: np.ndarray
) -> np.ndarray:
    """The ``n_c`` nearest neighbours of every bird, found with a cell list.

    Cells within ``k`` steps along each axis are searched, starting at ``k = 1``;
    they contain every bird within ``k * min(cell side)``. If the ``n_c``-th
    nearest candidate is farther than that, ``k`` grows, so the result is exact.
    Ties in distance go to the lower index.

    Args:
        pos: ``(N, 3)`` positions.
        box: ``(3,)`` box sides.
        n_c: neighbours per bird (``< N``).
        ncell: ``(3,)`` cells per axis.

    Returns:
        ``(N, n_c)`` int64 neighbour indices, each row sorted increasingly.

    Compiled twice like :func:`verlet_list_cells`:
    ``topological_neighbours_cells_serial`` is the single-threaded twin.
    """
    n = pos.shape[0]
    cell_of, cell_start, cell_particles = build_cell_list(pos, box, ncell)
    nx, ny, nz = ncell[0], ncell[1], ncell[2]
    side = min(box[0] / nx, min(box[1] / ny, box[2] / nz))
    best_d = np.empty((n, n_c))
    best_j = np.empty((n, n_c), dtype=np.int64)
    bx, by, bz = box[0], box[1], box[2]
    for i in prange(n):
        c = cell_of[i]
        xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
        cx = c // (ny * nz)
        cy = (c // nz) % ny
        cz = c % nz
        k = 1
        while True:
            # Offsets -k..k, clipped so that no cell is visited twice along an axis.
            kx0, kx1 = (-k, k) if 2 * k + 1 < nx else (0, nx - 1)
            ky0, ky1 = (-k, k) if 2 * k + 1 < ny else (0, ny - 1)
            kz0, kz1 = (-k, k) if 2 * k + 1 < nz else (0, nz - 1)
            m = 0
            for ox in range(kx0, kx1 + 1):
                ix = (cx + ox) % nx
                for oy in range(ky0, ky1 + 1):
                    iy = (cy + oy) % ny
                    for oz in range(kz0, kz1 + 1):
                        o = (ix * ny + iy) * nz + (cz + oz) % nz
                        for q in range(cell_start[o], cell_start[o + 1]):
                            j = cell_particles[q]
                            if j == i:
                                continue
                            d2 = _dist2s(pos[j, 0] - xi, pos[j, 1] - yi, pos[j, 2] - zi, bx, by, bz)
                            # Insert (d2, j) into row i's sorted top-n_c (written out,
                            # not a helper taking the arrays: see _dist2).
                            if m == n_c and not _before(
                                d2, j, best_d[i, n_c - 1], best_j[i, n_c - 1]
                            ):
                                continue
                            p = m if m < n_c else n_c - 1
                            while p > 0 and _before(d2, j, best_d[i, p - 1], best_j[i, p - 1]):
                                best_d[i, p] = best_d[i, p - 1]
                                best_j[i, p] = best_j[i, p - 1]
                                p -= 1
                            best_d[i, p] = d2
                            best_j[i, p] = j
                            if m < n_c:
                                m += 1
            full = 2 * k + 1 >= nx and 2 * k + 1 >= ny and 2 * k + 1 >= nz
            reach = k * side
            if full or (m == n_c and best_d[i, n_c - 1] <= reach * reach):
                break
            k += 1
        _insertion_sort(best_j[i], 0, n_c)
    return best_j


topological_neighbours_cells, topological_neighbours_cells_serial = parallel_and_serial(
    topological_neighbours_cells, "topological_neighbours_cells_serial"
)


@njit(cache=True)
def topological_neighbours_brute(pos: np.ndarray, box: np.ndarray, n_c: int) -> np.ndarray:
    """Brute-force twin of :func:`topological_neighbours_cells` (full sort per bird)."""
    n = pos.shape[0]
    out = np.empty((n, n_c), dtype=np.int64)
    d2 = np.empty(n)
    for i in range(n):
        for j in range(n):
            d2[j] = _dist2(pos, i, j, box)
        d2[i] = np.inf
        # argsort is stable ("mergesort"), so equal distances keep index order.
        order = np.argsort(d2, kind="mergesort")
        sel = np.sort(order[:n_c])
        out[i] = sel
    return out


def csr_from_table(table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Turn an ``(N, n_c)`` neighbour table into the CSR ``(offsets, nbrs)`` form."""
    n, n_c = table.shape
    offsets = np.arange(0, (n + 1) * n_c, n_c, dtype=np.int64)
    return offsets, np.ascontiguousarray(table, dtype=np.int64).reshape(-1)


class CellGeometry:
    """Cell grid and neighbour-cell table for one box and list radius (built once).

    Args:
        box: ``(3,)`` box sides.
        r_list: smallest cell side (the list radius).
    """

    def __init__(self, box: np.ndarray, r_list: float) -> None:
        self.box = np.asarray(box, dtype=np.float64)
        self.r_list = float(r_list)
        self.ncell = cell_grid(self.box, self.r_list)
        self.table, self.tcount = neighbour_cell_table(self.ncell)

    def verlet(
        self, pos: np.ndarray, serial: bool = False, r_list: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """CSR list of all pairs closer than ``r_list`` (default: the grid's own radius).

        A smaller radius than the grid's is served by the same cells (each still at
        least that wide). ``serial``: build on one thread.
        """
        r = self.r_list if r_list is None else float(r_list)
        if r > self.r_list:
            raise ValueError(f"r_list={r:g}: this cell grid serves radii up to {self.r_list:g}")
        build = verlet_list_cells_serial if serial else verlet_list_cells
        return build(pos, self.box, self.ncell, self.table, self.tcount, r)


@njit(cache=True, parallel=True)
def filter_csr(
    pos: np.ndarray, box: np.ndarray, offsets: np.ndarray, nbrs: np.ndarray, r_cut: float
) -> tuple[np.ndarray, np.ndarray]:
    """The pairs of a candidate list closer than ``r_cut``: exact ``n_ij`` from a Verlet list.

    The distance test is the builders' own (general minimum image, strict ``<``), so
    filtering a Verlet list that covers ``pos`` gives exactly what a fresh build at
    radius ``r_cut`` would (rows stay sorted).

    Args:
        pos: ``(N, 3)`` positions.
        box: ``(3,)`` box sides.
        offsets, nbrs: CSR candidates (a superset of the pairs within ``r_cut``).
        r_cut: interaction radius (length).

    Returns:
        ``(offsets, nbrs)`` of the pairs with ``r_ij < r_cut``.
    """
    n = pos.shape[0]
    r2 = r_cut * r_cut
    counts = np.zeros(n + 1, dtype=np.int64)
    for i in prange(n):
        k = 0
        for q in range(offsets[i], offsets[i + 1]):
            if _dist2(pos, i, nbrs[q], box) < r2:
                k += 1
        counts[i + 1] = k
    out_off = np.cumsum(counts)
    out = np.empty(out_off[n], dtype=np.int64)
    for i in prange(n):
        k = out_off[i]
        for q in range(offsets[i], offsets[i + 1]):
            j = nbrs[q]
            if _dist2(pos, i, j, box) < r2:
                out[k] = j
                k += 1
    return out_off, out


@njit(cache=True)
def max_relative_drift2(pos: np.ndarray, ref_pos: np.ndarray, box: np.ndarray) -> float:
    r"""Largest squared displacement since ``ref_pos`` relative to the mean one.

    With :math:`d_i` the minimum-image displacement of bird ``i`` and :math:`\bar d`
    their mean, returns :math:`\max_i |d_i - \bar d|^2`. A Verlet list of radius
    ``r_c + skin`` built at ``ref_pos`` still holds every pair closer than ``r_c`` at
    ``pos`` while this is at most ``(skin / 2)^2``: any common shift may be removed,
    and displacements only matter modulo the box, so folding is safe even after the
    flock crossed the box (a fold that splits the flock can only force a rebuild).

    Args:
        pos: ``(N, 3)`` current positions in the box.
        ref_pos: ``(N, 3)`` positions when the list was built.
        box: ``(3,)`` box sides.
    """
    n = pos.shape[0]
    d = np.empty((n, 3))
    mean = np.zeros(3)
    for i in range(n):
        for a in range(3):
            d[i, a] = fold_1d(pos[i, a] - ref_pos[i, a], box[a], 0.5 * box[a])
            mean[a] += d[i, a]
    mean /= n
    best = 0.0
    for i in range(n):
        ex = d[i, 0] - mean[0]
        ey = d[i, 1] - mean[1]
        ez = d[i, 2] - mean[2]
        best = max(best, ex * ex + ey * ey + ez * ez)
    return best
