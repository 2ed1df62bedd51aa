"""Connected speed correlation ``C(r)`` (eq. 15) and correlation length (eq. 17).

Eq. (15) of the paper, on one snapshot::

    C(r) = sum_{i != j} dv_i dv_j delta(r - r_ij) / sum_{i != j} delta(r - r_ij),
    dv_i = |v_i| - (1/N) sum_k |v_k|,

estimated as a histogram over ORDERED pairs ``i != j`` (self-pairs excluded) in
bins ``[b dr, (b + 1) dr)``; ``r_ij`` is the minimum-image distance in the
periodic orthorhombic box. ``C`` has units of speed squared, ``r`` of length.
Bins without pairs have ``C = NaN``.

Sum rule: when the bins cover all pairs (the default ``r_max=None``),
``sum_b numerator_b = sum_{i != j} dv_i dv_j = (sum_i dv_i)^2 - sum_i dv_i^2
= -sum_i dv_i^2``, which is why ``C`` always has a zero.

Eq. (17)::

    xi = int_0^{r0} r C(r) dr / int_0^{r0} C(r) dr,   r0 = first zero of C.

Estimators (``method``):

* ``"exact"``: all N(N-1)/2 pairs in a numba kernel, O(N^2) (about 2.5 min at
  N = 262144 on 2 cores). The reference.
* ``"fast"``: O(N + M log M). Nearest-grid-point (NGP) sums of ``dv`` and of
  unit weights on a periodic grid of ``M`` points and spacing ``h`` (default
  ``min(0.5 a, max(L)/160)``, ``a = (V/N)^(1/3)``: 0.4 at L = 64), their
  autocorrelations by FFT (``scipy.fft``; both fields packed into one complex grid,
  ``dv`` sums as the real part and counts as the imaginary part, so one complex
  transform each way serves both), histogrammed by the length of the grid
  displacement in the SAME bins; the self-pairs are removed exactly from bin 0,
  and a cell-list pass moves every pair closer than ``r_exact`` (default
  ``4.0 a`` up to N ~ 50000, down to ``2.0 a`` at N = 262144: a fixed work budget,
  :data:`FAST_REACH_BUDGET`) -- in true distance or in grid displacement -- from
  its grid bin to its exact bin. Consequences:

  - bins below ``r_exact`` are EXACT (a cloud-in-cell estimator's errors sit at
    r < 2, on the lattice-like shells of the pair distribution);
  - above ``r_exact`` each pair is binned by its grid displacement, which
    differs from the true one by less than ``h`` per axis: both numerator and
    pair count see the same smoothing of ``C(r)`` over about one grid cell;
  - pair counts are exact integers (each pair lands in exactly one bin), and the
    sum rule holds for ``"fast"`` too, to FFT rounding (~1e-14 relative at
    N = 4096);
  - a box with a side shorter than ``2 (r_exact + |h|)`` (``|h|`` the grid cell
    diagonal; 5.4 at density 1) is binned exactly instead.

  Measured ``|xi_fast / xi_exact - 1|`` on synthetic ordered flocks
  (:func:`flockenv.observables.synthetic.synthetic_flock`: cubic lattice of
  spacing 1 jittered by sigma in {0.1, 0.3, 5 (~uniform)}, scale-free and
  short-range speed fields, polarization 0.998; dr = 0.25; default options):

  ======  =========  =======  ======  =============================  ==============
  N       snapshots  max      rms     fast: wall s (CPU s), 2 thr    exact: CPU s
  ======  =========  =======  ======  =============================  ==============
  4096    60         1.9e-3   5.3e-4  0.2-0.3 (0.3)                  0.08
  32768   18         9.4e-4   3.2e-4  0.25-0.5 (0.4)                 2.7
  262144  2          1.4e-4   --      0.4-0.55 (0.8); 0.9-1.1 busy   190
  ======  =========  =======  ======  =============================  ==============

  (N = 262144: sigma = 0.2, seed 1, errors -1.4e-4 scale-free and +6e-5
  short-range; "busy": while other jobs shared the 2 cores. The sweeps used
  seeds 0-9 at N = 4096 and 0-2 at N = 32768, and ``correlation_length`` with
  the pair counts, i.e. as :class:`SpeedCorrelation` computes it. These rows
  predate the budgeted ``r_exact``, i.e. used ``4 a`` at every N.)

  Since the December 2026 speed-ups (``r_exact = 2 a`` at N = 262144, and a branch-free
  short-pair pass), on simulated weak-rewiring flocks (marginal control,
  ``v0 = 0.1``, ``T = 5e-4``, ``lam = 0.1``, lattice start; xi ~ 1, r0 ~ 4-10):

  ======  ====================  =========  ===========================
  N       time units simulated  xi error   fast: wall s, 2 busy cores
  ======  ====================  =========  ===========================
  4096    100-300 (3 snaps.)    <= 2.6e-3  (exact path under "auto")
  32768   100-300 (3 snaps.)    <= 8.2e-4  --
  262144  50                    +1.7e-3    0.46-0.65 (was 1.15-2.06)
  ======  ====================  =========  ===========================

  With both fields packed into one complex FFT (later in December 2026; pair counts
  unchanged, numerators equal to ~1e-15 relative on these snapshots), N = 262144 takes
  0.32-0.38 s on synthetic snapshots (``benchmarks/bench_correlation.py``, 2 threads),
  of which the exact short-pair pass is about half and the two FFTs a quarter.

  (N = 262144 reference: the same estimator with ``r_exact = 12``, i.e. exact
  in every bin below r = 12 > r0, which agrees with ``"exact"`` to 1e-15 at
  N = 32768. Near-lattice snapshots, 30 time units after the lattice start,
  are the hard case: at N = 32768 ``r_exact = 2`` gave 1.1e-2, ``4`` gives
  5.8e-3, hence the budget keeps ``4 a`` there.)

  ``r0`` moves more (up to ~2 % for the short-range field, whose zero crossing
  is flat and noisy). Commands: ``benchmarks/bench_correlation.py --full``
  (timings, N = 262144) and ``--sweep`` (the error statistics). With a coarser
  grid the error grows
  roughly like ``h``; ``h = dr`` exactly is a poor choice (grid displacement
  lengths pile up on bin edges: a +2e-3 bias was measured at h = dr = 0.25).
* ``"auto"``: exact for ``N <= 8192`` (:data:`AUTO_EXACT_MAX_N`; below that the O(N^2)
  kernel is faster than the grid), fast above.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import scipy.fft

from flockenv.observables import _correlation_kernels as _k
from flockenv.sim.cells import build_cell_list, cell_grid, cell_sorted_coordinates
from flockenv.sim.space import wrap_into

__all__ = [
    "AUTO_EXACT_MAX_N",
    "MIN_PAIRS",
    "ExactCorrelationLength",
    "SpeedCorrelation",
    "correlation_length",
    "scalar_correlation_counts",
    "speed_correlation",
    "speed_correlation_counts",
    "speed_fluctuations",
]

#: ``method="auto"`` uses the exact O(N^2) kernel up to this many particles.
AUTO_EXACT_MAX_N = 8192
#: Default grid spacing of the fast estimator, in units of the mean interparticle
#: distance ``a = (V/N)^(1/3)`` (an upper bound; the grid is fitted to the box).
FAST_GRID_SPACING = 0.5
#: Default distance below which the fast estimator bins every pair exactly, in units of
#: ``a``: the largest default; large flocks get less (:data:`FAST_REACH_BUDGET`).
FAST_R_EXACT = 4.0
#: Smallest default exact distance, in units of ``a``: the NGP grid's own errors sit at
#: ``r < 2`` (lattice-like shells of the pair distribution).
FAST_R_EXACT_MIN = 2.0
#: Work budget of the exact short-pair pass, ``N (r_exact + |h|)^3 / a^3``: the default
#: ``r_exact`` is the largest within it, clipped to ``[FAST_R_EXACT_MIN, FAST_R_EXACT] a``.
#: Chosen so that N = 262144 gets ``r_exact = 2 a`` (0.5 s in all; 4 a took 1.1 s) while
#: N <= 32768 keeps ``4 a``, which near-lattice snapshots (a few tens of time units
#: after a lattice start) need there to stay within 1 %.
FAST_REACH_BUDGET = 5.1e6
#: The default grid has at least this many points along the longest box side: below
#: N ~ 500k a finer grid costs little (160^3 points: ~0.25 s CPU for FFTs and histogram)
#: and cuts the error at N = 4096 from 1.3e-2 (h = 0.5) to 2e-3 (h = 0.1).
FAST_MIN_GRID = 160
#: ``correlation_length`` ignores bins with fewer ordered pairs when given the counts.
MIN_PAIRS = 100
#: Largest FFT grid of the fast estimator (2^28 points: 4 GiB as the packed complex128 field).
_MAX_GRID_POINTS = 2**28
#: Number of work chunks of the parallel kernels (fixed, so results do not depend on threads).
_N_CHUNKS = 64
#: The exact pair kernels (this module's all-pairs histogram and the leave-one-out
#: partner sums) run single-threaded up to this many particles: the same chunks and
#: reduction order, so the same bits, without the thread pool's start-up, which costs
#: more than the few thousand pairs of an RL-sized flock (N = 64: 13 us serial against
#: 33 us threaded with one core busy; the env refreshes xi of every small flock).
SERIAL_MAX_N = 128

_METHODS = ("auto", "exact", "fast")


# ---------------------------------------------------------------------------
# Input checks


def _as_box(box: np.ndarray | float) -> np.ndarray:
    b = np.asarray(box, dtype=np.float64)
    if b.ndim == 0:
        b = np.full(3, float(b))
    if b.shape != (3,):
        raise ValueError(f"box must be a scalar or have shape (3,), got shape {b.shape}")
    if not np.all(np.isfinite(b)) or np.any(b <= 0.0):
        raise ValueError(f"box sides must be finite and > 0, got {b}")
    return b


def _as_positions(pos: np.ndarray, box: np.ndarray) -> np.ndarray:
    p = np.asarray(pos, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"pos must have shape (N, 3), got shape {p.shape}")
    if p.shape[0] < 2:
        raise ValueError(f"pos must hold at least 2 particles, got {p.shape[0]}")
    if not np.all(np.isfinite(p)):
        raise ValueError("pos contains NaN or inf")
    # Kernels assume coordinates in [0, L_a); wrapping a copy costs little and
    # tolerates snapshots taken before the simulator's own wrap.
    p = np.array(p, dtype=np.float64, order="C", copy=True)
    wrap_into(p, box)
    return p


def _check_bins(dr: float, r_max: float | None) -> None:
    if not (isinstance(dr, (int, float, np.floating, np.integer)) and math.isfinite(dr) and dr > 0):
        raise ValueError(f"dr must be a finite number > 0, got {dr!r}")
    if r_max is not None and not (math.isfinite(r_max) and r_max > 0):
        raise ValueError(f"r_max must be None or a finite number > 0, got {r_max!r}")


def speed_fluctuations(vel: np.ndarray, n: int | None = None) -> np.ndarray:
    """Speed fluctuations ``dv_i = |v_i| - (1/N) sum_k |v_k|`` (eq. 16).

    The mean is subtracted twice (the second time removes the rounding residue
    of the first), so ``sum_i dv_i`` is at the level of ``N * eps * |dv|``.

    Args:
        vel: ``(N, 3)`` velocities.
        n: expected N (checked when given).

    Returns:
        ``(N,)`` float64 speed fluctuations (units of speed).

    Raises:
        ValueError: on a wrong shape or non-finite velocities.
    """
    v = np.asarray(vel, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vel must have shape (N, 3), got shape {v.shape}")
    if n is not None and v.shape[0] != n:
        raise ValueError(f"vel must have as many rows as pos ({n}), got {v.shape[0]}")
    if not np.all(np.isfinite(v)):
        raise ValueError("vel contains NaN or inf")
    return _speed_fluctuations(v)


def _speed_fluctuations(v: np.ndarray) -> np.ndarray:
    # The arithmetic of speed_fluctuations on checked (N, 3) float64 velocities.
    s = np.sqrt(np.einsum("ij,ij->i", v, v))
    dv = s - s.mean()
    dv -= dv.mean()
    return dv


def _bins(box: np.ndarray, dr: float, r_max: float | None) -> tuple[np.ndarray, float]:
    """Edges ``b dr`` and the squared inclusion limit passed to the kernels."""
    cover_all = r_max is None
    if cover_all:
        r_max = float(np.sqrt(np.sum((0.5 * box) ** 2)))
    q = r_max / dr
    # A tolerance so that r_max = 10.0, dr = 0.25 gives 40 bins, not 41.
    nbins = max(1, int(math.ceil(q - 1e-9 * max(1.0, q))))
    edges = dr * np.arange(nbins + 1, dtype=np.float64)
    r_hi2 = math.inf if cover_all else float(edges[-1]) ** 2
    return edges, r_hi2


# ---------------------------------------------------------------------------
# Estimators


def _exact_counts(
    pos: np.ndarray, w: np.ndarray, box: np.ndarray, edges: np.ndarray, r_hi2: float
) -> tuple[np.ndarray, np.ndarray]:
    n = pos.shape[0]
    dr = edges[1] - edges[0]
    kernel = _k.all_pairs_histogram_serial if _serial_pairs(n) else _k.all_pairs_histogram
    return kernel(pos, w, box, 1.0 / dr, edges.size - 1, r_hi2, _triangle_chunks(n))


def _serial_pairs(n: int) -> bool:
    """Whether the exact pair kernels of ``n`` particles take their single-threaded twin."""
    return n <= SERIAL_MAX_N


@functools.lru_cache(maxsize=64)
def _triangle_chunks(n: int) -> np.ndarray:
    """Row ranges of the ``i < j`` triangle in ``_N_CHUNKS`` chunks of similar pair numbers.

    Row ``i`` holds ``n - 1 - i`` pairs, so the cumulative count is quadratic in ``i``.
    Read-only and cached per ``n`` (an env refreshes one size often).
    """
    pairs_before = np.concatenate(([0], np.cumsum(n - 1 - np.arange(n, dtype=np.int64))))
    targets = np.linspace(0, pairs_before[-1], _N_CHUNKS + 1)
    row_bounds = np.searchsorted(pairs_before, targets).astype(np.int64)
    row_bounds[0], row_bounds[-1] = 0, n
    row_bounds = np.maximum.accumulate(row_bounds)
    row_bounds.setflags(write=False)
    return row_bounds


def _grid_tables(box: np.ndarray, ngrid: np.ndarray) -> tuple[np.ndarray, ...]:
    """Squared physical length of ``k = 0 .. n//2`` grid steps, per axis."""
    h = box / ngrid
    return tuple((np.arange(n // 2 + 1) * h[a]) ** 2 for a, n in enumerate(ngrid))


def _fast_counts(
    pos: np.ndarray,
    w: np.ndarray,
    box: np.ndarray,
    edges: np.ndarray,
    r_hi2: float,
    grid_spacing: float,
    r_exact: float | None,
    workers: int | None,
) -> tuple[np.ndarray, np.ndarray]:
    dr = edges[1] - edges[0]
    nbins = edges.size - 1
    inv_dr = 1.0 / dr
    ngrid = np.array(
        [scipy.fft.next_fast_len(int(math.ceil(L / grid_spacing)), real=True) for L in box],
        dtype=np.int64,
    )
    h = box / ngrid
    h_diag = float(np.sqrt(np.sum(h * h)))
    if r_exact is None:
        a = float(np.prod(box) / pos.shape[0]) ** (1.0 / 3.0)
        r_budget = a * (FAST_REACH_BUDGET / pos.shape[0]) ** (1.0 / 3.0) - h_diag
        r_exact = min(FAST_R_EXACT * a, max(FAST_R_EXACT_MIN * a, r_budget))
    # A grid displacement is off the true one by < h_a per axis, so every pair to
    # correct is closer than r_exact + |h|.
    reach = r_exact + h_diag * (1.0 + 1e-9) + 1e-12
    if 2.0 * reach > float(box.min()):
        # The image-shift cell loop needs L_a >= 2 reach; such boxes are small
        # (or thin): bin every pair exactly.
        return _exact_counts(pos, w, box, edges, r_hi2)
    tx, ty, tz = _grid_tables(box, ngrid)
    # Weights brought to O(1) by a power of two (exact), so that the packed field's
    # rounding is relative to both parts alike; undone exactly on the histogram.
    rms = float(np.sqrt(np.mean(w * w))) if w.size else 0.0
    scale = 2.0 ** -round(math.log2(rms)) if rms > 0.0 else 1.0
    rho, gidx = _k.deposit_ngp(pos, w, box, ngrid, scale)
    if workers is None:
        workers = max(1, _numba_threads())
    # Periodic autocorrelations sum_x rho(x) rho(x + k) = IFFT |FFT rho|^2, for both
    # fields with one complex transform each way (see _k.split_power).
    f = scipy.fft.fftn(rho, workers=workers, overwrite_x=True)
    del rho
    _k.split_power(f)
    acf = scipy.fft.ifftn(f, workers=workers, overwrite_x=True)
    del f
    num, cnt, dev = _k.grid_histogram(acf.real, acf.imag, tx, ty, tz, inv_dr, nbins, r_hi2)
    del acf
    num /= scale * scale
    if dev > 0.05:
        # Counts are integers; a large residue means the FFT lost precision.
        raise RuntimeError(f"FFT pair counts are off an integer by {dev:.3g}")
    # Self-pairs all have displacement 0, i.e. bin 0, in the grid histogram.
    num[0] -= float(np.dot(w, w))
    cnt[0] -= pos.shape[0]
    ncell = cell_grid(box, reach)
    _, cell_start, order = build_cell_list(pos, box, ncell)
    n_cells = int(np.prod(ncell))
    cell_bounds = np.linspace(0, n_cells, min(_N_CHUNKS, n_cells) + 1).astype(np.int64)
    # Cell-sorted copies: the pair loop then reads contiguous memory.
    xs, ys, zs = cell_sorted_coordinates(pos, order)
    ws = w[order]
    gx, gy, gz = (np.ascontiguousarray(gidx[order, a]) for a in range(3))
    # Grid steps a pair within reach can have: k_a h_a < reach + h_a.
    km = np.minimum(np.floor(reach / h).astype(np.int64) + 2, ngrid // 2 + 1)
    g2tab, gbtab = _k.grid_bin_table(tx, ty, tz, km, inv_dr, nbins, r_hi2)
    # Short pairs: exact bins instead of grid bins.
    d_num, d_cnt = _k.grid_correction(
        xs,
        ys,
        zs,
        ws,
        box,
        gx,
        gy,
        gz,
        ngrid,
        g2tab,
        gbtab,
        tx,
        ty,
        tz,
        inv_dr,
        nbins,
        r_hi2,
        r_exact * r_exact,
        reach * reach,
        ncell,
        cell_start,
        cell_bounds,
        int(np.diff(cell_start).max()),
    )
    return num + d_num, cnt + d_cnt


def _numba_threads() -> int:
    import numba

    return int(numba.get_num_threads())


def scalar_correlation_counts(
    pos: np.ndarray,
    values: np.ndarray,
    box: np.ndarray | float,
    dr: float = 0.25,
    r_max: float | None = None,
    method: str = "auto",
    *,
    grid_spacing: float | None = None,
    r_exact: float | None = None,
    workers: int | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pair histogram of ``values_i * values_j`` over ordered pairs ``i != j``.

    The general form of eq. (15): ``values`` are used as given (not centred).

    Args:
        pos: ``(N, 3)`` positions (length units); wrapped into ``[0, L_a)``.
        values: ``(N,)`` scalar per particle (e.g. speed fluctuations).
        box: ``(3,)`` box sides ``(L1, L2, L3)`` or a scalar ``L`` (cube).
        dr: bin width (length units), > 0.
        r_max: largest distance binned, rounded UP to a whole number of bins
            (the last bin is closed on the right). ``None``: half the box
            diagonal ``sqrt(sum_a (L_a / 2)^2)``, i.e. every pair; then the sum
            rule ``sum(numerator) = (sum values)^2 - sum values^2`` holds.
        method: ``"exact"``, ``"fast"`` or ``"auto"`` (see module docstring).
        grid_spacing: fast only: largest grid spacing (length units); default
            ``min(FAST_GRID_SPACING * a, max(box) / FAST_MIN_GRID)`` with
            ``a = (V/N)^(1/3)`` (0.4 at L = 64, 0.2 at L = 32, density 1).
        r_exact: fast only: pairs closer than this (length units) are binned
            exactly; default ``FAST_R_EXACT * a`` (4.0 at density 1) down to
            ``FAST_R_EXACT_MIN * a`` for large N (:data:`FAST_REACH_BUDGET`:
            2.0 at N = 262144, about 2.7 at N = 131072, 4.0 up to N ~ 50000).
        workers: fast only: FFT threads (default: numba's thread count).

    Returns:
        ``(edges, numerator, n_pairs)``: ``(nbins + 1,)`` bin edges ``b dr``,
        ``(nbins,)`` float64 ``sum values_i values_j`` and ``(nbins,)`` int64
        ordered-pair counts per bin.

    Raises:
        ValueError: on bad shapes, non-finite input, ``dr <= 0``, ``r_max <= 0``,
            unknown ``method`` or bad fast options.
    """
    if method not in _METHODS:
        raise ValueError(f"method must be one of {_METHODS}, got {method!r}")
    _check_bins(dr, r_max)
    b = _as_box(box)
    p = _as_positions(pos, b)
    w = np.asarray(values, dtype=np.float64)
    if w.shape != (p.shape[0],):
        raise ValueError(f"values must have shape ({p.shape[0]},), got shape {w.shape}")
    if not np.all(np.isfinite(w)):
        raise ValueError("values contains NaN or inf")
    w = np.ascontiguousarray(w)
    a = float(np.prod(b) / p.shape[0]) ** (1.0 / 3.0)  # mean interparticle distance
    if grid_spacing is None:
        grid_spacing = min(FAST_GRID_SPACING * a, float(b.max()) / FAST_MIN_GRID)
    if not (math.isfinite(grid_spacing) and grid_spacing > 0):
        raise ValueError(f"grid_spacing must be a finite number > 0, got {grid_spacing!r}")
    if r_exact is not None and not (math.isfinite(r_exact) and r_exact >= 0):
        raise ValueError(f"r_exact must be a finite number >= 0, got {r_exact!r}")
    n_grid = float(np.prod(np.ceil(b / grid_spacing)))
    if n_grid > _MAX_GRID_POINTS:
        raise ValueError(
            f"grid_spacing {grid_spacing!r} gives a grid of {n_grid:.3g} points "
            f"(limit {_MAX_GRID_POINTS:.3g}); use a larger grid_spacing"
        )
    edges, r_hi2 = _bins(b, float(dr), r_max)
    if method == "auto":
        method = "exact" if p.shape[0] <= AUTO_EXACT_MAX_N else "fast"
    if method == "exact":
        num, cnt = _exact_counts(p, w, b, edges, r_hi2)
    else:
        num, cnt = _fast_counts(p, w, b, edges, r_hi2, grid_spacing, r_exact, workers)
    return edges, num, cnt


def speed_correlation_counts(
    pos: np.ndarray,
    vel: np.ndarray | None,
    box: np.ndarray | float,
    dr: float = 0.25,
    r_max: float | None = None,
    method: str = "auto",
    *,
    values: np.ndarray | None = None,
    **fast_options: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Numerator and pair counts of eq. (15) per distance bin.

    ``C = numerator / n_pairs``. With the default ``r_max=None`` the bins cover
    all pairs and ``numerator.sum() == -sum_i dv_i^2`` (measured: 1e-14 relative
    at N = 4096, 1e-12 with ``"fast"`` at N = 262144).

    Args:
        pos: ``(N, 3)`` positions.
        vel: ``(N, 3)`` velocities (ignored when ``values`` is given).
        box: ``(3,)`` box sides or a scalar (cube).
        dr: bin width, > 0.
        r_max: see :func:`scalar_correlation_counts`.
        method: ``"exact"``, ``"fast"`` or ``"auto"``.
        values: precomputed ``(N,)`` fluctuations used as given instead of
            ``speed_fluctuations(vel)``.
        **fast_options: ``grid_spacing``, ``r_exact``, ``workers`` of the fast
            estimator.

    Returns:
        ``(edges, numerator, n_pairs)`` as in :func:`scalar_correlation_counts`.
    """
    if values is None:
        if vel is None:
            raise ValueError("vel is required when values is not given")
        n = np.shape(pos)[0] if np.ndim(pos) == 2 else None
        values = speed_fluctuations(vel, n)
    return scalar_correlation_counts(pos, values, box, dr, r_max, method, **fast_options)


def _ratio(num: np.ndarray, cnt: np.ndarray) -> np.ndarray:
    c = np.full(num.shape, np.nan)
    ok = cnt > 0
    c[ok] = num[ok] / cnt[ok]
    return c


def speed_correlation(
    pos: np.ndarray,
    vel: np.ndarray | None,
    box: np.ndarray | float,
    dr: float = 0.25,
    r_max: float | None = None,
    method: str = "auto",
    *,
    values: np.ndarray | None = None,
    **fast_options: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Connected speed correlation function, eq. (15).

    ``C(bin) = sum_{i != j, r_ij in bin} dv_i dv_j / n_pairs(bin)``.

    Args:
        pos: ``(N, 3)`` positions (length units), in or wrapped into ``[0, L_a)``.
        vel: ``(N, 3)`` velocities (ignored when ``values`` is given).
        box: ``(3,)`` box sides or a scalar (cube).
        dr: bin width (length units), > 0.
        r_max: largest distance, rounded up to whole bins; ``None`` (default):
            the half box diagonal, so all pairs are binned.
        method: ``"exact"``, ``"fast"`` or ``"auto"`` (module docstring).
        values: optional precomputed ``(N,)`` fluctuations, used as given.
        **fast_options: ``grid_spacing``, ``r_exact``, ``workers``.

    Returns:
        ``(r, C)``: bin centres ``(b + 1/2) dr`` and ``C`` (speed^2); ``NaN`` in
        bins without pairs. For ``xi`` prefer :class:`SpeedCorrelation` (or pass
        the counts of :func:`speed_correlation_counts` to
        :func:`correlation_length`), which ignores bins with very few pairs.
    """
    edges, num, cnt = speed_correlation_counts(
        pos, vel, box, dr, r_max, method, values=values, **fast_options
    )
    return 0.5 * (edges[:-1] + edges[1:]), _ratio(num, cnt)


# ---------------------------------------------------------------------------
# Correlation length


def correlation_length(
    r: np.ndarray,
    C: np.ndarray,
    n_pairs: np.ndarray | None = None,
    min_pairs: int = MIN_PAIRS,
) -> tuple[float, float]:
    """Correlation length of eq. (17), ``xi = int_0^r0 r C dr / int_0^r0 C dr``.

    Discretisation (all of it exact for the function it integrates):

    * NaN samples (empty bins) are dropped, i.e. ``C`` is interpolated
      linearly across them; so are bins with fewer than ``min_pairs`` ordered
      pairs when ``n_pairs`` is given. Why: the noise of ``C`` in a bin of ``n``
      ordered pairs is ``var(dv) sqrt(2/n)``, and the sparse bins below the
      nearest-neighbour shell then decide the sign of the first sample. On a
      jittered lattice (sigma = 0.1, N = 4096) a first bin holding ONE pair made
      ``xi = 0`` in 2 of 10 snapshots; at ``n = 100``, ``sqrt(2/n) = 0.14``.
    * ``C(r)`` is the piecewise-linear interpolant of the remaining samples,
      held constant at the first sample's value on ``[0, r_first]`` (for bin
      centres this is the midpoint rule on the first half bin; no data exist
      there to do better).
    * ``r0``: the first sample with ``C <= 0`` and the positive sample before
      it are joined linearly; ``r0`` is where that line is zero.
    * Both integrals are taken exactly for that piecewise-linear ``C``: per
      segment ``[a, b]``, ``int C = (b - a)(C_a + C_b)/2`` (trapezoid) and
      ``int r C = (b - a)[(2a + b) C_a + (a + 2b) C_b]/6``. Hence a linear decay
      ``C = c (1 - r/r0)`` sampled from ``r = 0`` gives ``xi = r0/3`` exactly.

    Special cases:

    * ``C`` never reaches zero: integrate over the whole sampled range and
      return ``r0 = NaN`` (``xi`` is then a lower bound on the eq. 17 value).
    * The first valid sample is already ``<= 0``: no positive correlation is
      resolved; return ``(0.0, 0.0)``.
    * No finite sample: ``(NaN, NaN)``.

    Args:
        r: ``(n,)`` increasing sample positions (e.g. bin centres), >= 0.
        C: ``(n,)`` correlation values (NaN allowed).
        n_pairs: optional ``(n,)`` ordered-pair counts of the bins (from
            :func:`speed_correlation_counts`; :class:`SpeedCorrelation` passes
            them). Without it every finite sample is used.
        min_pairs: bins with fewer pairs are ignored (only with ``n_pairs``).

    Returns:
        ``(xi, r0)`` in the length units of ``r``.

    Raises:
        ValueError: if shapes differ, ``r`` is not 1-D, finite and strictly
            increasing, or ``r < 0``, or ``C`` holds inf.
    """
    r = np.asarray(r, dtype=np.float64)
    C = np.asarray(C, dtype=np.float64)
    if r.ndim != 1 or C.shape != r.shape:
        raise ValueError(f"r and C must be 1-D of equal length, got {r.shape} and {C.shape}")
    if not np.all(np.isfinite(r)) or np.any(np.diff(r) <= 0) or (r.size and r[0] < 0):
        raise ValueError("r must be finite, >= 0 and strictly increasing")
    ok = np.isfinite(C)
    if np.any(np.isinf(C)):
        raise ValueError("C contains inf")
    if n_pairs is not None:
        n_pairs = np.asarray(n_pairs)
        if n_pairs.shape != r.shape:
            raise ValueError(f"n_pairs must have shape {r.shape}, got {n_pairs.shape}")
        ok &= n_pairs >= min_pairs
    return _correlation_length(r, C, ok)


def _correlation_length(r: np.ndarray, C: np.ndarray, ok: np.ndarray) -> tuple[float, float]:
    # The arithmetic of correlation_length on checked samples, ``ok`` the ones it uses.
    rr, cc = r[ok], C[ok]
    if rr.size == 0:
        return math.nan, math.nan
    if cc[0] <= 0.0:
        return 0.0, 0.0
    nonpos = np.flatnonzero(cc <= 0.0)
    if nonpos.size:
        k = int(nonpos[0])
        ra, ca, rb, cb = rr[k - 1], cc[k - 1], rr[k], cc[k]
        r0 = float(ra + ca * (rb - ra) / (ca - cb))
        rr = np.append(rr[:k], r0)
        cc = np.append(cc[:k], 0.0)
    else:
        r0 = math.nan
    # Constant extension down to r = 0.
    if rr[0] > 0.0:
        rr = np.concatenate(([0.0], rr))
        cc = np.concatenate(([cc[0]], cc))
    if rr.size == 1:
        # A single positive sample at r = 0: no range to integrate over.
        return 0.0, r0
    a, b = rr[:-1], rr[1:]
    ca, cb = cc[:-1], cc[1:]
    width = b - a
    den = float(np.sum(width * (ca + cb)) / 2.0)
    num = float(np.sum(width * ((2.0 * a + b) * ca + (a + 2.0 * b) * cb)) / 6.0)
    return num / den, r0


class SpeedCorrelation:
    """Speed correlation of one snapshot, freud-style (``compute`` then read).

    The attributes are set by :meth:`compute`.

    Attributes:
        edges: ``(nbins + 1,)`` bin edges.
        r: ``(nbins,)`` bin centres.
        C: ``(nbins,)`` eq. (15), NaN for empty bins.
        numerator: ``(nbins,)`` ``sum dv_i dv_j`` per bin.
        n_pairs: ``(nbins,)`` int64 ordered-pair counts.
        xi: eq. (17) correlation length (bins with fewer than ``min_pairs``
            pairs ignored).
        r0: first zero of ``C`` (NaN if none).

    Args:
        dr: bin width.
        r_max: see :func:`speed_correlation`.
        method: ``"exact"``, ``"fast"`` or ``"auto"``.
        min_pairs: bins with fewer ordered pairs are ignored by ``xi``, ``r0``
            (see :func:`correlation_length`).
        **fast_options: ``grid_spacing``, ``r_exact``, ``workers``.
    """

    def __init__(
        self,
        dr: float = 0.25,
        r_max: float | None = None,
        method: str = "auto",
        min_pairs: int = MIN_PAIRS,
        **fast_options: float,
    ) -> None:
        _check_bins(dr, r_max)
        if method not in _METHODS:
            raise ValueError(f"method must be one of {_METHODS}, got {method!r}")
        self.dr = float(dr)
        self.r_max = r_max
        self.method = method
        self.min_pairs = int(min_pairs)
        self.fast_options = dict(fast_options)
        self.edges: np.ndarray | None = None
        self.r: np.ndarray | None = None
        self.C: np.ndarray | None = None
        self.numerator: np.ndarray | None = None
        self.n_pairs: np.ndarray | None = None
        self.xi: float = math.nan
        self.r0: float = math.nan

    def compute(
        self,
        pos: np.ndarray,
        vel: np.ndarray | None,
        box: np.ndarray | float,
        values: np.ndarray | None = None,
    ) -> SpeedCorrelation:
        """Compute ``C(r)``, ``xi`` and ``r0`` for one snapshot; returns ``self``."""
        self.edges, self.numerator, self.n_pairs = speed_correlation_counts(
            pos, vel, box, self.dr, self.r_max, self.method, values=values, **self.fast_options
        )
        self.r = 0.5 * (self.edges[:-1] + self.edges[1:])
        self.C = _ratio(self.numerator, self.n_pairs)
        self.xi, self.r0 = correlation_length(self.r, self.C, self.n_pairs, self.min_pairs)
        return self


class ExactCorrelationLength:
    """``xi`` and ``r0`` of eq. (17) over all pairs, for many snapshots of one geometry.

    What :func:`speed_correlation_counts` (``method="exact"``, every pair binned) and
    :func:`correlation_length` of its bin centres give, bitwise (tested), for a caller
    that measures the same ``N`` and box many times -- the env refreshes ``xi`` every
    time unit, and for a 27-bird flock the checks and set-up of those general
    functions cost ~15x the pair loop. Here the box, the bins, the kernel and its
    chunks are checked and built once; a snapshot is checked for its shape and for
    finite values only. Positions are wrapped into ``[0, L_a)`` as
    :func:`scalar_correlation_counts` wraps them.

    Args:
        n: number of particles, ``>= 2``.
        box: ``(3,)`` box sides or a scalar (cube).
        dr: bin width (length units), > 0.
        min_pairs: bins with fewer ordered pairs are ignored (:func:`correlation_length`).

    Raises:
        ValueError: ``n < 2``, a bad box or ``dr``.
    """

    def __init__(
        self, n: int, box: np.ndarray | float, dr: float = 0.25, min_pairs: int = MIN_PAIRS
    ) -> None:
        if int(n) != n or n < 2:
            raise ValueError(f"n must be an integer >= 2, got {n!r}")
        _check_bins(dr, None)
        self.n = int(n)
        self.box = _as_box(box)
        self.min_pairs = int(min_pairs)
        self.edges, self._r_hi2 = _bins(self.box, float(dr), None)
        #: ``(nbins,)`` bin centres, the samples of ``C``.
        self.r = 0.5 * (self.edges[:-1] + self.edges[1:])
        self._inv_dr = 1.0 / (self.edges[1] - self.edges[0])  # as _exact_counts has it
        self._kernel = (
            _k.all_pairs_histogram_serial if _serial_pairs(self.n) else _k.all_pairs_histogram
        )
        self._chunks = _triangle_chunks(self.n)

    def compute(self, pos: np.ndarray, vel: np.ndarray) -> tuple[float, float]:
        """``(xi, r0)`` of one snapshot (``r0`` NaN if ``C`` does not reach zero).

        Args:
            pos: ``(n, 3)`` float64 positions (finite).
            vel: ``(n, 3)`` float64 velocities (finite).

        Raises:
            ValueError: a shape other than ``(n, 3)``, or a value not finite.
        """
        shape = (self.n, 3)
        if np.shape(pos) != shape or np.shape(vel) != shape:
            raise ValueError(
                f"pos and vel must have shape {shape}, got {np.shape(pos)} and {np.shape(vel)}"
            )
        p = np.array(pos, dtype=np.float64, order="C", copy=True)
        v = np.asarray(vel, dtype=np.float64)
        # The two checks that matter (a NaN position would index the histogram out of
        # its bins); the general functions' others hold by construction here.
        if not (np.isfinite(p).all() and np.isfinite(v).all()):
            raise ValueError("pos or vel contains NaN or inf")
        wrap_into(p, self.box)
        dv = _speed_fluctuations(v)
        num, cnt = self._kernel(
            p, dv, self.box, self._inv_dr, self.edges.size - 1, self._r_hi2, self._chunks
        )
        C = np.full(num.shape, np.nan)
        np.divide(num, cnt, out=C, where=cnt > 0)
        return _correlation_length(self.r, C, np.isfinite(C) & (cnt >= self.min_pairs))
