"""Cell lists for periodic orthorhombic boxes.

A cell list bins particles into ``n_a = floor(L_a / r_cut)`` cells per axis, so
each cell side is ``>= r_cut`` and every pair closer than ``r_cut`` sits in the
same or an adjacent cell (27 cells with periodic wrap). With fewer than three
cells along an axis, adjacent cells repeat; :func:`neighbour_cell_table` removes
the duplicates so no pair is visited twice.

Particles of one cell are stored in increasing index order (a stable counting
sort), which makes every loop built on these lists deterministic.
"""

from __future__ import annotations

import numpy as np
from numba import njit


def cell_grid(box: np.ndarray, r_cut: float) -> np.ndarray:
    """Number of cells per axis, ``max(1, floor(L_a / r_cut))``.

    Args:
        box: ``(3,)`` box sides.
        r_cut: smallest allowed cell side.

    Returns:
        ``(3,)`` int64 cell counts.
    """
    return np.maximum(1, np.floor(np.asarray(box, dtype=np.float64) / r_cut)).astype(np.int64)


@njit(cache=True)
def neighbour_cell_table(ncell: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For every cell, the distinct cells within one step (periodic).

    Args:
        ncell: ``(3,)`` int64 cells per axis.

    Returns:
        ``(table, count)``: ``table`` is ``(n_cells, 27)`` int64 with the
        neighbour cell ids of each cell (itself included) in the first
        ``count[c]`` columns, sorted increasingly.
    """
    nx, ny, nz = ncell[0], ncell[1], ncell[2]
    n_cells = nx * ny * nz
    table = np.full((n_cells, 27), -1, dtype=np.int64)
    count = np.zeros(n_cells, dtype=np.int64)
    for cx in range(nx):
        for cy in range(ny):
            for cz in range(nz):
                c = (cx * ny + cy) * nz + cz
                k = 0
                for dx in range(-1, 2):
                    for dy in range(-1, 2):
                        for dz in range(-1, 2):
                            ox = (cx + dx) % nx
                            oy = (cy + dy) % ny
                            oz = (cz + dz) % nz
                            o = (ox * ny + oy) * nz + oz
                            dup = False
                            for m in range(k):
                                if table[c, m] == o:
                                    dup = True
                                    break
                            if not dup:
                                table[c, k] = o
                                k += 1
                count[c] = k
                table[c, :k] = np.sort(table[c, :k])
    return table, count


@njit(cache=True)
def build_cell_list(
    pos: np.ndarray, box: np.ndarray, ncell: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bin particles into cells with a stable counting sort.

    Args:
        pos: ``(N, 3)`` float64 positions in ``[0, L_a)``.
        box: ``(3,)`` float64 box sides.
        ncell: ``(3,)`` int64 cells per axis (from :func:`cell_grid`).

    Returns:
        ``(cell_of, cell_start, cell_particles)``: ``cell_of`` is ``(N,)`` the
        cell of each particle; particles of cell ``c`` are
        ``cell_particles[cell_start[c]:cell_start[c + 1]]``, increasing.
    """
    n = pos.shape[0]
    nx, ny, nz = ncell[0], ncell[1], ncell[2]
    n_cells = nx * ny * nz
    cell_of = np.empty(n, dtype=np.int64)
    counts = np.zeros(n_cells + 1, dtype=np.int64)
    for i in range(n):
        ix = int(pos[i, 0] / box[0] * nx)
        iy = int(pos[i, 1] / box[1] * ny)
        iz = int(pos[i, 2] / box[2] * nz)
        # Guard against x == L after rounding and tiny negatives.
        ix = min(max(ix, 0), nx - 1)
        iy = min(max(iy, 0), ny - 1)
        iz = min(max(iz, 0), nz - 1)
        c = (ix * ny + iy) * nz + iz
        cell_of[i] = c
        counts[c + 1] += 1
    cell_start = np.cumsum(counts)
    fill = cell_start[:-1].copy()
    cell_particles = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = cell_of[i]
        cell_particles[fill[c]] = i
        fill[c] += 1
    return cell_of, cell_start, cell_particles


@njit(cache=True)
def cell_sorted_coordinates(
    pos: np.ndarray, order: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Coordinates in cell order, one contiguous array per axis.

    Pair loops that scan a cell list read the birds of each cell from contiguous
    memory this way instead of gathering ``pos[j]`` per candidate.

    Args:
        pos: ``(N, 3)`` float64 positions.
        order: ``(N,)`` int64 particle indices in cell order (``cell_particles`` of
            :func:`build_cell_list`).

    Returns:
        ``(xs, ys, zs)``: ``(N,)`` float64 each, ``xs[q] = pos[order[q], 0]``.
    """
    n = order.shape[0]
    xs = np.empty(n)
    ys = np.empty(n)
    zs = np.empty(n)
    for q in range(n):
        j = order[q]
        xs[q] = pos[j, 0]
        ys[q] = pos[j, 1]
        zs[q] = pos[j, 2]
    return xs, ys, zs
