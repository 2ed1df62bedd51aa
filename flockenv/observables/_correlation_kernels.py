"""Numba kernels behind :mod:`flockenv.observables.correlation`.

Every kernel histograms ``w_i w_j`` (the numerator of eq. 15) and the pair
count (its denominator) over ORDERED pairs ``i != j`` into bins of width ``dr``
starting at ``r = 0``. Unordered pairs ``i < j`` are visited once and counted
twice, so numerators and counts are exactly even multiples of the single-pair
terms.

Determinism: parallel loops run over a FIXED number of work chunks (never the
thread count), each chunk fills its own histogram row in a fixed order, and the
rows are summed in chunk order afterwards. The result is therefore bitwise
identical for any number of threads and any scheduling.

The binning function :func:`bin_index` is shared by all kernels, and grid
displacements are always squared through the same per-axis tables
(``tx[kx] + ty[ky] + tz[kz]``, also behind :func:`grid_bin_table`), so a pair
moved from its grid bin to its true bin by :func:`grid_correction` is removed
from exactly the bin in which :func:`grid_histogram` put it.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from flockenv.sim.jit import parallel_and_serial


@njit(cache=True, inline="always")
def fold(d: float, length: float, half: float) -> float:
    """Minimum image of a difference of two coordinates in ``[0, L)``.

    ``|d| < L`` for such coordinates, so one conditional shift is enough; it is
    cheaper than the ``rint`` of :func:`flockenv.sim.space.minimum_image_1d`
    in the O(N^2) loop and gives the same distance.
    """
    if d > half:
        return d - length
    if d < -half:
        return d + length
    return d


@njit(cache=True, inline="always")
def bin_index(r2: float, inv_dr: float, nbins: int, r_hi2: float) -> int:
    """Bin of a squared distance, or ``-1`` when it lies beyond ``r_hi``.

    Bin ``b`` is ``[b dr, (b + 1) dr)``; the last bin is closed on the right
    (``r = nbins dr`` falls into it), and with ``r_hi2 = inf`` every distance
    beyond the last edge is put into the last bin (used when the bins cover all
    pairs, so that rounding at the half box diagonal loses no pair).
    """
    if r2 > r_hi2:
        return -1
    b = int(np.sqrt(r2) * inv_dr)
    if b >= nbins:
        b = nbins - 1
    return b


@njit(cache=True)
def reduce_rows(num: np.ndarray, cnt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sum per-chunk histogram rows in chunk order (deterministic reduction)."""
    nbins = num.shape[1]
    out_num = np.zeros(nbins)
    out_cnt = np.zeros(nbins, dtype=np.int64)
    for c in range(num.shape[0]):
        for b in range(nbins):
            out_num[b] += num[c, b]
            out_cnt[b] += cnt[c, b]
    return out_num, out_cnt


def all_pairs_histogram(
    pos: np.ndarray,
    w: np.ndarray,
    box: np.ndarray,
    inv_dr: float,
    nbins: int,
    r_hi2: float,
    row_bounds: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Exact O(N^2) histogram of ``sum_{i != j} w_i w_j`` and of the pair count.

    Args:
        pos: ``(N, 3)`` float64 positions in ``[0, L_a)``.
        w: ``(N,)`` float64 values (``delta v_i`` for eq. 15).
        box: ``(3,)`` float64 box sides.
        inv_dr: ``1 / dr``.
        nbins: number of bins.
        r_hi2: squared upper limit (``inf``: every pair).
        row_bounds: ``(n_chunks + 1,)`` int64 row ranges ``[a_c, a_{c+1})`` of
            the ``i < j`` triangle, chosen so that chunks hold similar numbers of
            pairs.

    Returns:
        ``(numerator, n_pairs)`` over ordered pairs, ``(nbins,)`` each.
    """
    n = pos.shape[0]
    n_chunks = row_bounds.shape[0] - 1
    num = np.zeros((n_chunks, nbins))
    cnt = np.zeros((n_chunks, nbins), dtype=np.int64)
    lx, ly, lz = box[0], box[1], box[2]
    hx, hy, hz = 0.5 * lx, 0.5 * ly, 0.5 * lz
    # Two passes per row: the bins of all partners j > i first (a loop without stores
    # to the histogram, which the compiler vectorises: folds, sqrt and truncation on
    # whole registers), then the histogram in increasing j, the order of the one-pass
    # loop, so the sums are bitwise the same. The scatter into the histogram had kept
    # the distance arithmetic scalar: 2.7-4.6x at N = 1024 on one thread, the same
    # at N = 27 (in-process A/B, random positions in the 64x4x4 box and the 3^3 cube).
    xs = np.ascontiguousarray(pos[:, 0])
    ys = np.ascontiguousarray(pos[:, 1])
    zs = np.ascontiguousarray(pos[:, 2])
    bins = np.empty((n_chunks, n), dtype=np.int64)  # one scratch row per chunk
    for c in prange(n_chunks):
        bb = bins[c]
        for i in range(row_bounds[c], row_bounds[c + 1]):
            xi, yi, zi, wi = xs[i], ys[i], zs[i], w[i]
            for j in range(i + 1, n):
                dx = fold(xs[j] - xi, lx, hx)
                dy = fold(ys[j] - yi, ly, hy)
                dz = fold(zs[j] - zi, lz, hz)
                bb[j] = bin_index(dx * dx + dy * dy + dz * dz, inv_dr, nbins, r_hi2)
            for j in range(i + 1, n):
                b = bb[j]
                if b >= 0:
                    num[c, b] += wi * w[j]
                    cnt[c, b] += 1
    out_num, out_cnt = reduce_rows(num, cnt)
    # Ordered pairs: each unordered pair stands for (i, j) and (j, i).
    return 2.0 * out_num, 2 * out_cnt


# Small flocks (N <= correlation.SERIAL_MAX_N) take the single-threaded compilation:
# same chunks, same reduction, so the same bits, without the thread pool's start-up
# (~20 us on idle cores, far more on busy ones) that dwarfs their few thousand pairs.
all_pairs_histogram, all_pairs_histogram_serial = parallel_and_serial(
    all_pairs_histogram, "all_pairs_histogram_serial"
)


@njit(cache=True)
def deposit_ngp(
    pos: np.ndarray, w: np.ndarray, box: np.ndarray, ngrid: np.ndarray, scale: float
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest-grid-point (cell) assignment of ``w`` and of unit weights, packed.

    The two real fields share one complex grid, ``scale * rho_w + 1j * rho_1``,
    so that one complex FFT each way serves both (:func:`split_power`). Serial on
    purpose: scattered ``+=`` into a shared grid is not safe in ``prange``; at
    N = 262144 the call takes ~10-30 ms, most of it zeroing the 160^3 grid.

    Args:
        pos: ``(N, 3)`` positions in ``[0, L_a)``.
        w: ``(N,)`` values.
        box: ``(3,)`` box sides.
        ngrid: ``(3,)`` int64 grid points per axis.
        scale: factor on ``w`` (a power of two: exact, undone exactly by the caller),
            which brings the weighted field to the scale of the counts so that the
            rounding of one field does not swamp the other.

    Returns:
        ``(rho, gidx)``: the ``ngrid``-shaped complex128 field (real part ``scale``
        times the sum of ``w`` per cell, imaginary part the particle count per
        cell) and the ``(N, 3)`` int64 cell index of each particle.
    """
    n = pos.shape[0]
    nx, ny, nz = ngrid[0], ngrid[1], ngrid[2]
    rho = np.zeros((nx, ny, nz), dtype=np.complex128)
    gidx = np.empty((n, 3), dtype=np.int64)
    for i in range(n):
        ix = min(max(int(pos[i, 0] / box[0] * nx), 0), nx - 1)
        iy = min(max(int(pos[i, 1] / box[1] * ny), 0), ny - 1)
        iz = min(max(int(pos[i, 2] / box[2] * nz), 0), nz - 1)
        gidx[i, 0] = ix
        gidx[i, 1] = iy
        gidx[i, 2] = iz
        rho[ix, iy, iz] += complex(scale * w[i], 1.0)
    return rho, gidx


@njit(cache=True, parallel=True)
def split_power(f: np.ndarray) -> None:
    """Turn ``FFT(a + i b)`` of two real fields into ``|FFT a|^2 + i |FFT b|^2``, in place.

    With ``F = FFT(a + i b)`` and ``G_k = conj(F_{-k})``: ``FFT a = (F + G) / 2`` and
    ``FFT b = (F - G) / (2i)``, so ``|FFT a|_k^2 = |F_k + G_k|^2 / 4`` and
    ``|FFT b|_k^2 = |F_k - G_k|^2 / 4``. Both power spectra are real and even
    (``k -> -k``), so the inverse FFT of the result is ``acf_a + i acf_b``: the two
    periodic autocorrelations at the cost of one complex transform each way
    (0.15 s against 0.21 s for two real-to-complex pairs at 160^3 on 2 threads).
    ``k`` and ``-k`` share their value, so each pair is written once, by the
    iteration that owns the smaller flat index (no two threads touch one pair).
    """
    nx, ny, nz = f.shape
    for ixp in prange(nx):
        ix = np.int64(ixp)  # signed: the parfor index may be unsigned
        mx = (nx - ix) % nx
        for iy in range(ny):
            my = (ny - iy) % ny
            for iz in range(nz):
                mz = (nz - iz) % nz
                if (ix * ny + iy) * nz + iz > (mx * ny + my) * nz + mz:
                    continue
                fk = f[ix, iy, iz]
                gk = f[mx, my, mz].conjugate()
                s = fk + gk
                d = fk - gk
                q = complex(
                    0.25 * (s.real * s.real + s.imag * s.imag),
                    0.25 * (d.real * d.real + d.imag * d.imag),
                )
                f[ix, iy, iz] = q
                f[mx, my, mz] = q


@njit(cache=True, parallel=True)
def grid_histogram(
    a_w: np.ndarray,
    a_1: np.ndarray,
    tx: np.ndarray,
    ty: np.ndarray,
    tz: np.ndarray,
    inv_dr: float,
    nbins: int,
    r_hi2: float,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Histogram grid autocorrelations by the length of the grid displacement.

    ``a_w[k]`` is ``sum_{i, j} w_i w_j`` over pairs whose cell displacement is
    ``k`` (periodic), ``a_1[k]`` the number of such pairs (an integer up to FFT
    rounding; it is rounded here). The displacement of index ``m`` along an
    axis of ``n`` points has length ``min(m, n - m)`` cells; ``t*[|k|]`` holds
    its squared physical length.

    Returns:
        ``(numerator, n_pairs, max_dev)`` with ``max_dev`` the largest distance
        of ``a_1`` from an integer (a check on the FFT's accuracy).
    """
    nx, ny, nz = a_w.shape
    num = np.zeros((nx, nbins))
    cnt = np.zeros((nx, nbins), dtype=np.int64)
    dev = np.zeros(nx)
    for ixp in prange(nx):
        # Signed copy: the parfor index may be unsigned, and ``nx - ix`` must not be.
        ix = np.int64(ixp)
        kx = min(ix, nx - ix)
        worst = 0.0
        for iy in range(ny):
            ky = min(iy, ny - iy)
            rxy = tx[kx] + ty[ky]
            for iz in range(nz):
                kz = min(iz, nz - iz)
                b = bin_index(rxy + tz[kz], inv_dr, nbins, r_hi2)
                c = np.rint(a_1[ix, iy, iz])
                e = abs(a_1[ix, iy, iz] - c)
                if e > worst:
                    worst = e
                if b >= 0:
                    num[ix, b] += a_w[ix, iy, iz]
                    cnt[ix, b] += np.int64(c)
        dev[ix] = worst
    out_num, out_cnt = reduce_rows(num, cnt)
    return out_num, out_cnt, dev.max()


@njit(cache=True)
def grid_bin_table(
    tx: np.ndarray,
    ty: np.ndarray,
    tz: np.ndarray,
    km: np.ndarray,
    inv_dr: float,
    nbins: int,
    r_hi2: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Squared lengths and bins of the grid displacements ``k < km`` (per axis).

    Built with the same sums and :func:`bin_index` as :func:`grid_histogram`,
    so a table entry is exactly the bin the FFT histogram used.
    """
    g2 = np.empty((km[0], km[1], km[2]))
    gb = np.empty((km[0], km[1], km[2]), dtype=np.int64)
    for kx in range(km[0]):
        for ky in range(km[1]):
            rxy = tx[kx] + ty[ky]
            for kz in range(km[2]):
                g2[kx, ky, kz] = rxy + tz[kz]
                gb[kx, ky, kz] = bin_index(rxy + tz[kz], inv_dr, nbins, r_hi2)
    return g2, gb


@njit(cache=True, parallel=True)
def grid_correction(
    xs: np.ndarray,
    ys: np.ndarray,
    zs: np.ndarray,
    w: np.ndarray,
    box: np.ndarray,
    gx: np.ndarray,
    gy: np.ndarray,
    gz: np.ndarray,
    ngrid: np.ndarray,
    g2tab: np.ndarray,
    gbtab: np.ndarray,
    tx: np.ndarray,
    ty: np.ndarray,
    tz: np.ndarray,
    inv_dr: float,
    nbins: int,
    r_hi2: float,
    r_exact2: float,
    reach2: float,
    ncell: np.ndarray,
    cell_start: np.ndarray,
    cell_bounds: np.ndarray,
    max_occupancy: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Move short pairs from their grid bin to their exact bin.

    For every unordered pair with true distance ``r < r_exact`` or grid
    displacement length ``< r_exact``, subtract ``2 w_i w_j`` and 2 counts from
    the bin of the grid displacement and add them to the bin of the true
    distance. A grid displacement differs from the true one by less than one
    cell per axis, so all such pairs have ``r^2 < reach2 = (r_exact + |h|)^2``
    (``|h|`` the cell diagonal).

    Requirements: cells at least ``sqrt(reach2)`` wide and every box side at
    least ``2 sqrt(reach2)``. The 27 neighbour offsets of a cell are then 27
    distinct periodic IMAGES (with 2 cells along an axis, offsets -1 and +1 reach
    the same cell through different images), and no pair is closer than
    ``reach`` in two images, so each pair within reach is met exactly once, at
    its minimum-image distance. The image shift is applied once per cell pair,
    so the distance loop has no branch and vectorises (it writes squared
    distances to a per-chunk buffer, one allocation per chunk). Grid
    displacement lengths and bins come from tables (``g2tab``, ``gbtab`` from
    :func:`grid_bin_table`), with the ``t*`` tables as fallback beyond them.

    Args:
        xs: ``(N,)`` x coordinates SORTED BY CELL: entry ``k`` belongs to the cell
            ``c`` with ``cell_start[c] <= k < cell_start[c + 1]`` (contiguous
            memory in the pair loop).
        ys: y coordinates, sorted alike.
        zs: z coordinates, sorted alike.
        w: ``(N,)`` values, sorted alike.
        box: box sides.
        gx: ``(N,)`` int64 grid cell index along x, sorted alike.
        gy: the same along y.
        gz: the same along z.
        ngrid: grid points per axis.
        g2tab: squared grid displacement lengths for small ``|k|``.
        gbtab: their bins.
        tx: ``(nx // 2 + 1,)`` squared length of ``k`` grid steps along x.
        ty: the same along y.
        tz: the same along z.
        inv_dr: ``1 / dr``.
        nbins: number of bins.
        r_hi2: squared inclusion limit (see :func:`bin_index`).
        r_exact2: squared exact-binning distance.
        reach2: squared candidate distance (cells must be at least this wide).
        ncell: ``(3,)`` cells per axis (each ``>= 2`` by the requirements).
        cell_start: ``(n_cells + 1,)`` cell ranges in the sorted arrays.
        cell_bounds: ``(n_chunks + 1,)`` cell ranges of the work chunks.
        max_occupancy: largest number of particles in one cell.

    Returns:
        ``(d_numerator, d_n_pairs)``: corrections to add to the grid histogram.
    """
    n_chunks = cell_bounds.shape[0] - 1
    num = np.zeros((n_chunks, nbins))
    cnt = np.zeros((n_chunks, nbins), dtype=np.int64)
    nx, ny, nz = ncell[0], ncell[1], ncell[2]
    gnx, gny, gnz = ngrid[0], ngrid[1], ngrid[2]
    kmx, kmy, kmz = g2tab.shape[0], g2tab.shape[1], g2tab.shape[2]
    for ch in prange(n_chunks):
        r2buf = np.empty(max(max_occupancy, 1))
        jbuf = np.empty(max(max_occupancy, 1), dtype=np.int64)
        for c in range(cell_bounds[ch], cell_bounds[ch + 1]):
            cx = c // (ny * nz)
            cy = (c // nz) % ny
            cz = c % nz
            for ddx in range(-1, 2):
                ox = cx + ddx
                sx = 0.0
                if ox < 0:
                    ox += nx
                    sx = -box[0]
                elif ox >= nx:
                    ox -= nx
                    sx = box[0]
                for ddy in range(-1, 2):
                    oy = cy + ddy
                    sy = 0.0
                    if oy < 0:
                        oy += ny
                        sy = -box[1]
                    elif oy >= ny:
                        oy -= ny
                        sy = box[1]
                    for ddz in range(-1, 2):
                        oz = cz + ddz
                        sz = 0.0
                        if oz < 0:
                            oz += nz
                            sz = -box[2]
                        elif oz >= nz:
                            oz -= nz
                            sz = box[2]
                        o = (ox * ny + oy) * nz + oz
                        # Each unordered pair of cells once (with all its images);
                        # within one cell, j > i covers both signs of an image shift.
                        if o < c:
                            continue
                        o0 = cell_start[o]
                        o1 = cell_start[o + 1]
                        for i in range(cell_start[c], cell_start[c + 1]):
                            # Particle j of cell o seen through the image next to cell c.
                            xi = xs[i] - sx
                            yi = ys[i] - sy
                            zi = zs[i] - sz
                            j0 = i + 1 if o == c else o0
                            # Branch-free compaction of the candidates within reach
                            # (~15 % of them): a skip branch there is a coin flip
                            # the predictor misses, and it cost ~2x.
                            k = 0
                            for j in range(j0, o1):
                                dx = xs[j] - xi
                                dy = ys[j] - yi
                                dz = zs[j] - zi
                                r2 = dx * dx + dy * dy + dz * dz
                                r2buf[k] = r2
                                jbuf[k] = j
                                k += 1 if r2 < reach2 else 0
                            gxi, gyi, gzi, wi = gx[i], gy[i], gz[i], w[i]
                            for q in range(k):
                                r2 = r2buf[q]
                                j = jbuf[q]
                                kx = abs(gx[j] - gxi)
                                ky = abs(gy[j] - gyi)
                                kz = abs(gz[j] - gzi)
                                kx = min(kx, gnx - kx)
                                ky = min(ky, gny - ky)
                                kz = min(kz, gnz - kz)
                                if kx < kmx and ky < kmy and kz < kmz:
                                    g2 = g2tab[kx, ky, kz]
                                    bg = gbtab[kx, ky, kz]
                                else:
                                    g2 = tx[kx] + ty[ky] + tz[kz]
                                    bg = bin_index(g2, inv_dr, nbins, r_hi2)
                                bt = bin_index(r2, inv_dr, nbins, r_hi2)
                                # Branch-free move (whether a pair moves is another
                                # coin flip): a pair that stays adds +-0 to its bins,
                                # which leaves every sum bitwise unchanged.
                                move = (r2 < r_exact2 or g2 < r_exact2) and bt != bg
                                ft = 1 if move and bt >= 0 else 0
                                fg = 1 if move and bg >= 0 else 0
                                ww = 2.0 * wi * w[j]
                                bt_ = max(bt, 0)
                                bg_ = max(bg, 0)
                                num[ch, bt_] += ww * ft
                                cnt[ch, bt_] += 2 * ft
                                num[ch, bg_] -= ww * fg
                                cnt[ch, bg_] -= 2 * fg
    return reduce_rows(num, cnt)
