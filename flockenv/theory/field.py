"""Gaussian speed-fluctuation field on the simple-cubic lattice: expected ``C(r)`` and ``xi``.

The flock starts on the simple-cubic lattice of spacing 1 that fills the periodic box
(paper, Methods: density 1, ``r_c = 1.2``, 6 neighbours). While the network stays intact,
the radial (speed) part of the Methods dynamics linearised around ``|v_i| = v0``,
``delta_i = |v_i| - v0``, is

    d delta_i = -[2 g delta_i + J sum_j n_ij (delta_i - delta_j)] dt + sqrt(2 T) dW_i,

(linear control ``F = 2 g v_hat (v0 - |v|)``, alignment ``-J sum_j n_ij (v_i - v_j)``
projected on ``v_hat_i``, the radial noise component of variance ``2 T dt``). It is an
Ornstein-Uhlenbeck process with drift matrix ``A = J Delta + 2 g`` (``Delta`` the lattice
graph Laplacian), so its stationary covariance is

    Sigma = T (J Delta + 2 g)^(-1),    lambda_k = 2 sum_a (1 - cos k_a),   k_a = 2 pi m_a / L_a,

diagonal in Fourier space: ``Sigma_ij = (T/N) sum_k exp(i k.(x_i - x_j)) / (J lambda_k + 2 g)``.
The speed fluctuations of eq. (16), ``dv_i = |v_i| - (1/N) sum_k |v_k|``, are ``delta``
with its uniform (``k = 0``) mode projected out exactly, so their covariance is the same
sum without ``k = 0``; it is finite for ``g = 0`` (the massless field). Units: ``T`` is the
noise strength (speed^2 / time), ``J`` and ``g`` are rates (1 / time), covariances are
speed^2, lengths are lattice spacings.

Why the perpendicular velocity components drop out at leading order: the Ito drift of
``|v_i|`` is ``+2 T / |v_i|`` and the radial part of the alignment adds
``-J sum_j |v_j| (1 - cos theta_ij)``; for the Gaussian perpendicular field
``<theta_ij^2> = (2/3) T / (J v0^2)`` between lattice neighbours, so that term is
``-2 T / v0`` and the two cancel, leaving corrections of relative order ``tau = T / v0^2``.
Optional ``dt`` arguments give the exact stationary statistics of the simulator's Euler
scheme instead of continuous time (:func:`lattice_speed_covariance`).

The EXPECTED eq. (15) correlation on the lattice is the bin average of that covariance over
the ordered pairs ``i != j`` of each bin ``[b dr, (b + 1) dr)`` (minimum image), and the
reference ``xi`` is eq. (17) evaluated on it by
:func:`flockenv.observables.correlation.correlation_length`, the same code path and the
same bins (``r_max`` = half the box diagonal, all pairs binned; bins with fewer than
``ceil(min_pairs_per_bird N)`` ordered pairs skipped, as :func:`flockenv.simulate.simulate`
does). ``C`` is proportional to ``T``, so ``xi`` does not depend on ``T``.

Optionally the pair distances can be smeared by an isotropic Gaussian jitter of the pair
displacement (``pair_jitter``, standard deviation per axis, length units): birds that
wandered a little off their sites put part of a lattice shell into the neighbouring bins.
This matters for shells that sit exactly on a bin edge (``r = 1, 2, 3, ...`` for
``dr = 0.25``): on the exact lattice the nearest-neighbour shell lies in ``[1, 1.25)`` only,
with any jitter about half of it moves to ``[0.75, 1)``, which shifts the first sample of
``C`` and, through eq. (17)'s constant extension to ``r = 0``, ``xi``.

Marginal control (paper eq. 11, Methods force ``8 lam / v0^6 v (v0^2 - |v|^2)^3``) has no
quadratic term; near ``v0`` its radial force is ``-64 lam delta^3 / v0^2``. The Hartree
(self-consistent Gaussian) closure replaces ``delta^3`` by ``3 <delta^2> delta``, a linear
force ``-2 g_eff delta`` with

    g_eff = 96 lam <delta^2> / v0^2,     <delta^2> = (T / N) sum_k 1 / (J lambda_k + 2 g_eff),

solved by :func:`marginal_effective_stiffness`; the marginal ``xi`` is then the lattice
``xi`` at ``g = g_eff`` (:func:`marginal_correlation_length`).

Infinite-lattice constant (Watson's simple-cubic integral): ``W = int d^3k / (2 pi)^3
1 / lambda_k = 0.2527310098...`` (:data:`WATSON_W`), so an infinite massless lattice has
``<delta^2> = W T / J``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike
from scipy import integrate, special
from scipy.stats import ncx2

from flockenv.observables.correlation import correlation_length

__all__ = [
    "WATSON_W",
    "lattice_correlation_length",
    "lattice_laplacian_eigenvalues",
    "lattice_speed_correlation",
    "lattice_speed_covariance",
    "lattice_speed_variance",
    "linear_lattice_correlation_length",
    "marginal_correlation_length",
    "marginal_drift",
    "marginal_effective_stiffness",
    "marginal_speed_shift",
    "marginal_xi_ratio",
    "massless_correlation_length",
    "watson_integral",
]

#: Default ``min_pairs_per_bird`` of :class:`flockenv.simulate.RunConfig` (bins with fewer
#: than ``ceil(0.1 N)`` ordered pairs are skipped by eq. 17).
_MIN_PAIRS_PER_BIRD = 0.1
#: Hartree coefficient: ``F = -64 lam delta^3 / v0^2`` -> ``-2 g_eff delta`` with
#: ``2 g_eff = 3 * 64 lam <delta^2> / v0^2``.
_HARTREE = 96.0


# --------------------------------------------------------------------------------------------
# Input checks
# --------------------------------------------------------------------------------------------


def _lattice_box(box: int | Sequence[int] | np.ndarray) -> tuple[int, int, int]:
    """Validate a lattice box: a cube side or three integer sides ``>= 3``."""
    arr = np.asarray(box)
    if arr.ndim == 0:
        arr = np.full(3, arr)
    if arr.shape != (3,):
        raise ValueError(f"box must be an integer side L or three sides (L1, L2, L3), got {box!r}")
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"box must hold integers (lattice spacing 1), got {box!r}")
    f = arr.astype(float)
    if not np.all(np.isfinite(f)) or np.any(f != np.round(f)):
        raise ValueError(f"box sides must be integers (lattice spacing 1), got {box!r}")
    if np.any(f < 3):
        # With a side of 2 the +1 and -1 neighbours are the same bird: not 6 neighbours.
        raise ValueError(f"box sides must be >= 3 for a 6-neighbour lattice, got {box!r}")
    return int(f[0]), int(f[1]), int(f[2])


def _number(name: str, value: float, *, minimum: float = 0.0, strict: bool = False) -> float:
    """A finite real scalar ``>= minimum`` (``> minimum`` if ``strict``), else ValueError."""
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a real number, got {value!r}") from exc
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if (x <= minimum) if strict else (x < minimum):
        rel = ">" if strict else ">="
        raise ValueError(f"{name} must be {rel} {minimum:g}, got {value!r}")
    return x


def _array(name: str, value: ArrayLike, *, strict: bool) -> np.ndarray:
    """A float array of finite values ``>= 0`` (``> 0`` if ``strict``), else ValueError."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be real numbers, got {value!r}") from exc
    if arr.size == 0 or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite and non-empty, got {value!r}")
    if np.any(arr <= 0) if strict else np.any(arr < 0):
        rel = ">" if strict else ">="
        raise ValueError(f"{name} must be {rel} 0, got {value!r}")
    return arr


# --------------------------------------------------------------------------------------------
# Lattice modes and covariance
# --------------------------------------------------------------------------------------------


def lattice_laplacian_eigenvalues(box: int | Sequence[int]) -> np.ndarray:
    """Eigenvalues of the periodic simple-cubic graph Laplacian, on the FFT grid.

    ``lambda_k = 2 sum_a (1 - cos k_a)``, ``k_a = 2 pi m_a / L_a``, ``m_a = 0 .. L_a - 1``
    (``(Delta f)_i = sum_{j nn i} (f_i - f_j)``, 6 nearest neighbours).

    Args:
        box: cube side ``L`` or sides ``(L1, L2, L3)``, integers ``>= 3``.

    Returns:
        ``(L1, L2, L3)`` float64 array, in ``numpy.fft`` order (``[0, 0, 0]`` is ``k = 0``).

    Raises:
        ValueError: if ``box`` is not integer sides ``>= 3``.
    """
    sides = _lattice_box(box)
    parts = [2.0 * (1.0 - np.cos(2.0 * np.pi * np.arange(n) / n)) for n in sides]
    return parts[0][:, None, None] + parts[1][None, :, None] + parts[2][None, None, :]


def _mode_denominator(a: np.ndarray, dt: float, J: float, g: float) -> np.ndarray:
    """``a_k (1 - dt a_k / 2)``: the Euler-scheme mode variance is ``T`` over it."""
    if dt * (12.0 * J + 2.0 * g) >= 2.0:
        raise ValueError(
            f"dt={dt!r} is beyond the Euler stability limit 2 / (12 J + 2 g); use a smaller dt"
        )
    return a * (1.0 - 0.5 * dt * a)


def lattice_speed_covariance(
    box: int | Sequence[int],
    *,
    g: float = 0.0,
    J: float = 1.0,
    T: float = 1.0,
    dt: float = 0.0,
) -> np.ndarray:
    """Covariance ``<dv_i dv_j>`` of the zero-mode-free speed field vs displacement.

    ``G(d) = (T / N) sum_{k != 0} cos(k . d) / (J lambda_k + 2 g)`` (speed^2), the
    stationary covariance ``T (J Delta + 2 g)^(-1)`` of the linearised radial dynamics with
    the uniform mode projected out (``dv_i = |v_i| - mean speed`` removes it exactly). For
    ``g = 0`` and ``dt = 0`` this is ``T / J`` times the pseudo-inverse of ``Delta``.

    With ``dt > 0`` it is the exact stationary covariance of the Euler scheme the simulator
    runs, ``delta(t + dt) = (1 - dt A) delta + sqrt(2 T dt) xi``: per mode
    ``2 T dt / (1 - (1 - dt a_k)^2) = T / (a_k (1 - dt a_k / 2))``, ``a_k = J lambda_k + 2 g``.
    Its excess over ``dt = 0`` is ``T dt / 2`` on the diagonal plus ``O(dt^2)`` elsewhere,
    so it raises the variance (by 2.2 % at ``dt = 0.01``, ``J = 1``) but leaves ``C(r > 0)``
    and ``xi`` unchanged to ``O(dt^2)``.

    Args:
        box: cube side ``L`` or sides ``(L1, L2, L3)``, integers ``>= 3``.
        g: linear-control stiffness (1 / time), ``>= 0``.
        J: alignment strength (1 / time), ``> 0``.
        T: noise strength (speed^2 / time), ``>= 0``.
        dt: Euler time step (time), ``>= 0``; ``0`` is continuous time. Needs
            ``dt (12 J + 2 g) < 2`` (the scheme's stability limit).

    Returns:
        ``(L1, L2, L3)`` float64 array; entry ``[d1, d2, d3]`` is ``G`` at the lattice
        displacement ``(d1, d2, d3)`` (periodic; ``[0, 0, 0]`` is the variance).

    Raises:
        ValueError: on a bad ``box`` or a negative / non-finite ``g``, ``T``, or ``J <= 0``.
    """
    g = _number("g", g)
    J = _number("J", J, strict=True)
    T = _number("T", T)
    lam = lattice_laplacian_eigenvalues(box)
    den = _mode_denominator(J * lam + 2.0 * g, _number("dt", dt), J, g)
    inv = np.zeros_like(den)
    nz = np.ones(den.shape, dtype=bool)
    nz[0, 0, 0] = False  # the uniform mode, removed by subtracting the mean speed
    inv[nz] = 1.0 / den[nz]
    # ifftn includes the 1/N; the spectrum is real and even, so the result is real.
    return T * np.fft.ifftn(inv).real


def lattice_speed_variance(
    box: int | Sequence[int] | None = None,
    *,
    g: float = 0.0,
    J: float = 1.0,
    T: float = 1.0,
    N: float | None = None,
    uniform_mode: bool = True,
    dt: float = 0.0,
) -> float:
    """Local variance ``<delta^2>`` of the linearised radial field (speed^2).

    ``<delta^2> = (T / N) sum_k 1 / (J lambda_k + 2 g)`` (times ``1 / (1 - dt a_k / 2)``
    per mode for the Euler scheme, see :func:`lattice_speed_covariance`). With ``box``, the
    exact lattice sum (the ``k = 0`` term ``T / (2 g N)`` is the uniform mode, kept if
    ``uniform_mode``; without it this is the variance across birds of eq. 16's ``dv``).
    Without ``box``, the infinite-lattice integral ``T W(2 g / J) / J``
    (:func:`watson_integral`; massless: ``0.25273 T / J``), plus ``T / (2 g N)`` when ``N``
    is given and ``uniform_mode``.

    Args:
        box: lattice box (integer sides ``>= 3``) or ``None`` (infinite lattice).
        g: stiffness (1 / time), ``>= 0``.
        J: alignment strength (1 / time), ``> 0``.
        T: noise strength (speed^2 / time), ``>= 0``.
        N: group size for the uniform-mode term when ``box`` is ``None`` (ignored with a box).
        uniform_mode: include the ``k = 0`` term.
        dt: Euler time step, ``>= 0`` (``0``: continuous time).

    Returns:
        ``<delta^2>`` in speed^2 (``inf`` for ``g = 0`` with the uniform mode).

    Raises:
        ValueError: on bad arguments.
    """
    g = _number("g", g)
    J = _number("J", J, strict=True)
    T = _number("T", T)
    dt = _number("dt", dt)
    if N is not None:
        N = _number("N", N, minimum=1.0)
    return T * _mode_sum(box, g, J, dt, N, uniform_mode)


def _lattice_mode_sum(lam: np.ndarray, g: float, J: float, dt: float, uniform_mode: bool) -> float:
    """``(1/N) sum_k 1 / (a_k (1 - dt a_k / 2))`` over flat eigenvalues ``lam`` (k = 0 first)."""
    den = _mode_denominator(J * lam + 2.0 * g, dt, J, g)
    total = float(np.sum(1.0 / den[1:]))
    if uniform_mode:
        total += math.inf if g == 0.0 else 1.0 / den[0]
    return total / lam.size


def _mode_sum(
    box: int | Sequence[int] | None,
    g: float,
    J: float,
    dt: float,
    N: float | None,
    uniform_mode: bool,
) -> float:
    """The lattice mode sum of :func:`_lattice_mode_sum`, or its Brillouin-zone integral."""
    if box is not None:
        lam = lattice_laplacian_eigenvalues(box).ravel()
        return _lattice_mode_sum(lam, g, J, dt, uniform_mode)
    out = watson_integral(2.0 * g / J) / J
    if dt > 0.0:
        # 1/(a(1 - h a)) = 1/a + h/(1 - h a): the second term is smooth and periodic in k,
        # so a midpoint grid of 32^3 points integrates it to rounding.
        a = J * lattice_laplacian_eigenvalues(32) + 2.0 * g
        h = 0.5 * dt
        out += float(np.mean(h / _mode_denominator(a, dt, J, g) * a))
    if N is not None and uniform_mode:
        out += math.inf if g == 0.0 else 1.0 / (2.0 * g * (1.0 - dt * g) * N)
    return out


def watson_integral(m2: float = 0.0) -> float:
    """``W(m^2) = int d^3k / (2 pi)^3 1 / (lambda_k + m^2)`` over the Brillouin zone.

    Evaluated as ``int_0^inf exp(-m^2 t) [exp(-2 t) I_0(2 t)]^3 dt``
    (``1/a = int_0^inf exp(-a t) dt`` and ``int dk / 2pi exp(-2t(1 - cos k)) =
    exp(-2t) I_0(2t)``). ``W(0) = 0.25273100985866...`` (:data:`WATSON_W`): Watson's
    simple-cubic integral ``1.5163860592``, which has ``1 - sum cos k_a / 3 = lambda_k / 6``
    in the denominator, divided by 6. A periodic box of side ``L`` misses the small-``k``
    modes: ``(1/N) sum_{k != 0} 1 / lambda_k = W - 0.22578 / L + O(L^-3)`` (0.2246 at
    L = 8, 0.2386 at L = 16).

    Args:
        m2: squared mass ``2 g / J`` (dimensionless), ``>= 0``.

    Returns:
        ``W(m2)`` (dimensionless).

    Raises:
        ValueError: if ``m2`` is negative or not finite.
    """
    m2 = _number("m2", m2)

    def f(t: float) -> float:
        return math.exp(-m2 * t) * float(special.ive(0, 2.0 * t)) ** 3

    t1 = 50.0
    head, _ = integrate.quad(f, 0.0, t1, limit=200, epsabs=1e-14, epsrel=1e-12)
    # Beyond t1 split off the asymptote (4 pi t)^(-3/2) exp(-m2 t), integrated in closed
    # form (incomplete gamma of order -1/2); the remainder falls like t^(-5/2), which quad's
    # infinite-range rule handles without the roundoff the bare t^(-3/2) tail causes.
    c = (4.0 * math.pi) ** -1.5
    sm = math.sqrt(m2 * t1)
    asym = c * (
        2.0 * math.exp(-m2 * t1) / math.sqrt(t1) - 2.0 * math.sqrt(math.pi * m2) * math.erfc(sm)
    )

    def rest(t: float) -> float:
        return f(t) - c * math.exp(-m2 * t) * t**-1.5

    tail, _ = integrate.quad(rest, t1, math.inf, limit=200, epsabs=1e-14, epsrel=1e-10)
    return head + asym + tail


#: Watson's simple-cubic lattice constant in the normalisation of ``lambda_k`` above.
WATSON_W = 0.25273100985866


# --------------------------------------------------------------------------------------------
# Expected C(r) and xi
# --------------------------------------------------------------------------------------------


def _edges(sides: tuple[int, int, int], dr: float) -> np.ndarray:
    """Bin edges ``b dr`` covering all pairs, as the observable's default ``r_max=None``."""
    r_max = math.sqrt(sum((0.5 * s) ** 2 for s in sides))
    q = r_max / dr
    nbins = max(1, int(math.ceil(q - 1e-9 * max(1.0, q))))
    return dr * np.arange(nbins + 1, dtype=np.float64)


def _displacement_r2(sides: tuple[int, int, int]) -> np.ndarray:
    """Squared minimum-image length of every lattice displacement (integers, FFT layout)."""
    parts = [np.minimum(np.arange(n), n - np.arange(n)) ** 2 for n in sides]
    return parts[0][:, None, None] + parts[1][None, :, None] + parts[2][None, None, :]


def lattice_speed_correlation(
    box: int | Sequence[int],
    *,
    g: float = 0.0,
    J: float = 1.0,
    T: float = 1.0,
    dr: float = 0.25,
    pair_jitter: float = 0.0,
    dt: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Expected eq. (15) ``C(r)`` of the Gaussian speed field on the lattice.

    ``C_b = sum_{d in b, d != 0} w_b(d) G(d) / sum_{d != 0} w_b(d)`` with ``G`` from
    :func:`lattice_speed_covariance` and ``w_b(d)`` the fraction of the ``N`` ordered pairs
    of displacement ``d`` whose distance falls in bin ``b``: 0 or 1 on the exact lattice
    (``floor(|d| / dr)``, the observable's rule), the noncentral-chi probability
    ``P(|d + eta| in b)``, ``eta ~ N(0, pair_jitter^2 I_3)``, with jitter. Bins cover all
    pairs (the last one takes everything beyond its lower edge), as the observable with
    ``r_max=None``.

    Args:
        box: cube side ``L`` or sides ``(L1, L2, L3)``, integers ``>= 3``.
        g: linear stiffness (1 / time), ``>= 0``.
        J: alignment strength (1 / time), ``> 0``.
        T: noise strength (speed^2 / time), ``>= 0``; ``C`` is proportional to it.
        dr: bin width (lattice spacings), ``> 0``.
        pair_jitter: standard deviation per axis of the pair displacement about its lattice
            value (lattice spacings), ``>= 0``. Engine runs at ``tau = 0.002``, ``v0 = 0.1``
            measure 0.02-0.03 (nearest neighbours, a few hundred time units); from 0 to
            0.03 ``xi`` rises by 1.5 % at L = 8 (the r = 1 shell splits), then by < 0.3 %
            up to 0.05. The minimum-image folding of the jitter of
            a component equal to ``L_a / 2`` is ignored (it concerns shells at
            ``r >= L_a / 2``, beyond ``r0`` in the boxes checked).
        dt: Euler time step, ``>= 0`` (see :func:`lattice_speed_covariance`).

    Returns:
        ``(r, C, n_pairs)``: bin centres ``(b + 1/2) dr``, expected ``C`` (speed^2; NaN in
        bins without pairs) and the (expected, with jitter) ordered-pair counts per bin.

    Raises:
        ValueError: on a bad ``box``, ``dr <= 0``, negative ``g``, ``T``, ``pair_jitter``
            or ``J <= 0``.
    """
    sides = _lattice_box(box)
    dr = _number("dr", dr, strict=True)
    sigma = _number("pair_jitter", pair_jitter)
    G = lattice_speed_covariance(sides, g=g, J=J, T=T, dt=dt)
    n = int(np.prod(sides))
    edges = _edges(sides, dr)
    nb = edges.size - 1
    r2 = _displacement_r2(sides).ravel()
    Gf = G.ravel()
    # Group displacements by their (integer) squared length: one shell per value.
    shells, inv = np.unique(r2, return_inverse=True)
    g_sum = np.bincount(inv, weights=Gf)
    mult = np.bincount(inv).astype(np.float64)
    keep = shells > 0  # self pairs excluded, as in eq. (15)
    shells, g_sum, mult = shells[keep], g_sum[keep], mult[keep]
    if sigma == 0.0:
        b = np.minimum((np.sqrt(shells.astype(np.float64)) / dr).astype(np.int64), nb - 1)
        w = np.zeros((shells.size, nb))
        w[np.arange(shells.size), b] = 1.0
    else:
        # P(|d + eta| < e) = ncx2.cdf((e / sigma)^2, 3, |d|^2 / sigma^2).
        cdf = ncx2.cdf((edges[None, 1:-1] / sigma) ** 2, 3, shells[:, None] / sigma**2)
        cdf = np.concatenate([np.zeros((shells.size, 1)), cdf, np.ones((shells.size, 1))], 1)
        w = np.diff(cdf, axis=1)
    num = n * (g_sum @ w)
    cnt = n * (mult @ w)
    C = np.full(nb, np.nan)
    ok = cnt > 0
    C[ok] = num[ok] / cnt[ok]
    r = 0.5 * (edges[:-1] + edges[1:])
    return r, C, cnt


def lattice_correlation_length(
    box: int | Sequence[int],
    *,
    g: float = 0.0,
    J: float = 1.0,
    dr: float = 0.25,
    pair_jitter: float = 0.0,
    min_pairs_per_bird: float = _MIN_PAIRS_PER_BIRD,
) -> float:
    """Eq. (17) ``xi`` of the expected lattice ``C(r)`` (:func:`lattice_speed_correlation`).

    Computed by :func:`flockenv.observables.correlation.correlation_length` with the pair
    counts and ``min_pairs = max(1, ceil(min_pairs_per_bird N))``, exactly as
    :func:`flockenv.simulate.simulate` computes ``xi`` of one snapshot. Independent of ``T``.

    Args:
        box: cube side ``L`` or sides ``(L1, L2, L3)``, integers ``>= 3``.
        g: linear stiffness (1 / time), ``>= 0`` (``0``: massless).
        J: alignment strength (1 / time), ``> 0``.
        dr: bin width (lattice spacings), ``> 0``.
        pair_jitter: pair-displacement jitter per axis (lattice spacings), ``>= 0``.
        min_pairs_per_bird: bins with fewer than ``ceil(min_pairs_per_bird N)`` (expected)
            ordered pairs are skipped, ``>= 0``.

    Returns:
        ``xi`` in lattice spacings.

    Raises:
        ValueError: on bad arguments.
    """
    mpb = _number("min_pairs_per_bird", min_pairs_per_bird)
    r, C, cnt = lattice_speed_correlation(box, g=g, J=J, T=1.0, dr=dr, pair_jitter=pair_jitter)
    n = int(np.prod(_lattice_box(box)))
    xi, _ = correlation_length(r, C, cnt, max(1, math.ceil(mpb * n)))
    return xi


def massless_correlation_length(
    box: int | Sequence[int],
    *,
    J: float = 1.0,
    dr: float = 0.25,
    pair_jitter: float = 0.0,
    min_pairs_per_bird: float = _MIN_PAIRS_PER_BIRD,
) -> float:
    """Massless reference ``xi`` of claim (a): eq. (17) on the expected lattice ``C(r)``.

    The reference a scale-free flock is compared with: the speed field with no speed
    control (``g = 0``) and its zero mode removed, ``Sigma = (T / J) Delta^+`` (``Delta^+``
    the pseudo-inverse of the lattice Laplacian), binned and integrated as the observable
    does (:func:`lattice_correlation_length` with ``g = 0``). It is the finite-size value
    eq. (17) gives a perfectly scale-free field at this box and ``dr``, not ``L`` times a
    universal constant: ``xi / L`` falls at small ``L`` because of the lattice shells.

    Args:
        box: cube side ``L`` or sides ``(L1, L2, L3)``, integers ``>= 3``.
        J: alignment strength (1 / time), ``> 0`` (``xi`` does not depend on it).
        dr: bin width (lattice spacings), ``> 0``.
        pair_jitter: pair-displacement jitter per axis (lattice spacings), ``>= 0``.
        min_pairs_per_bird: see :func:`lattice_correlation_length`.

    Returns:
        ``xi`` in lattice spacings.

    Raises:
        ValueError: on bad arguments.
    """
    return lattice_correlation_length(
        box, g=0.0, J=J, dr=dr, pair_jitter=pair_jitter, min_pairs_per_bird=min_pairs_per_bird
    )


def linear_lattice_correlation_length(
    g: float,
    box: int | Sequence[int],
    *,
    J: float = 1.0,
    dr: float = 0.25,
    pair_jitter: float = 0.0,
    min_pairs_per_bird: float = _MIN_PAIRS_PER_BIRD,
) -> float:
    """Eq. (17) ``xi`` of linear control (paper eq. 4) on the lattice, massive field.

    ``Sigma = T (J Delta + 2 g)^(-1)`` without the zero mode; the bulk mass length is
    ``sqrt(J / (2 g))`` lattice spacings (6 neighbours). ``g -> 0`` is
    :func:`massless_correlation_length`.

    Args:
        g: stiffness (1 / time), ``>= 0``.
        box: cube side ``L`` or sides ``(L1, L2, L3)``, integers ``>= 3``.
        J: alignment strength (1 / time), ``> 0``.
        dr: bin width (lattice spacings), ``> 0``.
        pair_jitter: pair-displacement jitter per axis (lattice spacings), ``>= 0``.
        min_pairs_per_bird: see :func:`lattice_correlation_length`.

    Returns:
        ``xi`` in lattice spacings.

    Raises:
        ValueError: on bad arguments.
    """
    return lattice_correlation_length(
        box, g=g, J=J, dr=dr, pair_jitter=pair_jitter, min_pairs_per_bird=min_pairs_per_bird
    )


# --------------------------------------------------------------------------------------------
# Marginal control: Hartree closure
# --------------------------------------------------------------------------------------------


def _bisect_log(f, lo: float, hi: float, rtol: float = 1e-14) -> float:
    """Root of an increasing ``f`` on ``[lo, hi]`` (``f(lo) < 0 < f(hi)``), bisected in log."""
    for _ in range(400):
        mid = math.sqrt(lo * hi)
        if f(mid) > 0.0:
            hi = mid
        else:
            lo = mid
        if hi - lo <= rtol * hi:
            break
    return 0.5 * (lo + hi)


def marginal_effective_stiffness(
    lam: ArrayLike,
    T: float,
    J: float = 1.0,
    v0: float = 1.0,
    N: float | None = None,
    box: int | Sequence[int] | None = None,
    *,
    uniform_mode: bool = True,
    dt: float = 0.0,
) -> float | np.ndarray:
    """Hartree stiffness ``g_eff`` of marginal control (paper eq. 11).

    Near ``v0`` the Methods force ``8 lam / v0^6 v (v0^2 - |v|^2)^3`` is radially
    ``-64 lam delta^3 / v0^2`` (``delta = |v| - v0``). Replacing ``delta^3`` by
    ``3 <delta^2> delta`` gives ``-2 g_eff delta`` with the fixed point

        g_eff = 96 lam <delta^2> / v0^2,   <delta^2> = (T / N) sum_k 1 / (J lambda_k + 2 g_eff)

    (:func:`lattice_speed_variance`: the lattice sum with ``box``; the infinite-lattice
    integral without, plus the uniform mode ``T / (2 g_eff N)`` when ``N`` is given). The
    right side decreases and the left increases in ``g_eff``, so the root is unique; it is
    bracketed and bisected. Small ``lam``: ``g_eff ~ 96 W lam T / (J v0^2) = 24.3 lam tau / J``
    on the infinite lattice (``tau = T / v0^2``); the uniform mode adds
    ``g_eff >= sqrt(24 lam T / (N v0^2))``.

    Args:
        lam: marginal amplitude (1 / time), ``>= 0``; scalar or array.
        T: noise strength (speed^2 / time), ``>= 0``.
        J: alignment strength (1 / time), ``> 0``.
        v0: reference speed, ``> 0``.
        N: group size for the uniform mode (only without ``box``).
        box: lattice box (integer sides ``>= 3``); ``N`` is then ``L1 L2 L3``.
        uniform_mode: include the ``k = 0`` mode (finite ``N``).
        dt: Euler time step, ``>= 0`` (``0``: continuous time); see
            :func:`lattice_speed_covariance`.

    Returns:
        ``g_eff`` (1 / time), a float or an array shaped like ``lam`` (``0`` where
        ``lam = 0`` or ``T = 0``).

    Raises:
        ValueError: on negative or non-finite ``lam``/``T``, ``J <= 0``, ``v0 <= 0``,
            ``N < 1`` or a bad ``box``.
    """
    lam_arr = _array("lam", lam, strict=False)
    T = _number("T", T)
    J = _number("J", J, strict=True)
    v0 = _number("v0", v0, strict=True)
    dt = _number("dt", dt)
    if N is not None:
        N = _number("N", N, minimum=1.0)
    use_uniform = uniform_mode and (box is not None or N is not None)
    # The eigenvalues once, not at every step of the root finder.
    modes = None if box is None else lattice_laplacian_eigenvalues(box).ravel()

    def var(geff: float) -> float:
        if modes is not None:
            return T * _lattice_mode_sum(modes, geff, J, dt, use_uniform)
        return T * _mode_sum(None, geff, J, dt, N, use_uniform)

    out = np.zeros(lam_arr.shape)
    for idx, lm in np.ndenumerate(lam_arr):
        if lm == 0.0 or T == 0.0:
            continue
        a = _HARTREE * lm / (v0 * v0)

        def f(geff: float, a: float = a) -> float:
            return geff - a * var(geff)

        # f increases (var decreases in g_eff): grow hi until f(hi) > 0, then shrink lo
        # until f(lo) < 0; the bracket holds the unique root.
        hi = 1.0
        while f(hi) <= 0.0:
            hi *= 4.0
        lo = hi * 1e-3
        while f(lo) >= 0.0:
            lo *= 1e-3
        out[idx] = _bisect_log(f, lo, hi)
    return float(out) if out.ndim == 0 else out


def marginal_correlation_length(
    lam: ArrayLike,
    T: float,
    box: int | Sequence[int],
    *,
    J: float = 1.0,
    v0: float = 1.0,
    dr: float = 0.25,
    pair_jitter: float = 0.0,
    min_pairs_per_bird: float = _MIN_PAIRS_PER_BIRD,
    dt: float = 0.0,
) -> float | np.ndarray:
    """Eq. (17) ``xi`` of marginal control on the lattice in the Hartree closure.

    The lattice ``xi`` (:func:`lattice_correlation_length`) at ``g = g_eff`` from
    :func:`marginal_effective_stiffness` with the box's own modes and its uniform mode.

    Args:
        lam: marginal amplitude (1 / time), ``>= 0``; scalar or array.
        T: noise strength (speed^2 / time), ``>= 0``.
        box: cube side ``L`` or sides ``(L1, L2, L3)``, integers ``>= 3``.
        J: alignment strength (1 / time), ``> 0``.
        v0: reference speed, ``> 0``.
        dr: bin width (lattice spacings), ``> 0``.
        pair_jitter: pair-displacement jitter per axis (lattice spacings), ``>= 0``.
        min_pairs_per_bird: see :func:`lattice_correlation_length`.
        dt: Euler time step, ``>= 0``: enters ``<delta^2>`` and so ``g_eff``.

    Returns:
        ``xi`` in lattice spacings (float, or array shaped like ``lam``).

    Raises:
        ValueError: on bad arguments.
    """
    geff = np.asarray(marginal_effective_stiffness(lam, T, J, v0, box=box, dt=dt), dtype=float)
    xi = np.empty(geff.shape)
    for idx, ge in np.ndenumerate(geff):
        xi[idx] = lattice_correlation_length(
            box,
            g=float(ge),
            J=J,
            dr=dr,
            pair_jitter=pair_jitter,
            min_pairs_per_bird=min_pairs_per_bird,
        )
    return float(xi) if xi.ndim == 0 else xi


def marginal_xi_ratio(
    lam: ArrayLike,
    T: float,
    box: int | Sequence[int],
    *,
    J: float = 1.0,
    v0: float = 1.0,
    dr: float = 0.25,
    pair_jitter: float = 0.0,
    min_pairs_per_bird: float = _MIN_PAIRS_PER_BIRD,
    dt: float = 0.0,
) -> float | np.ndarray:
    """Ratio ``xi_marginal / xi_ref`` on the lattice (1 = as scale-free as the reference).

    :func:`marginal_correlation_length` over :func:`massless_correlation_length` at the same
    box, ``dr`` and jitter.

    Args:
        lam: marginal amplitude (1 / time), ``>= 0``; scalar or array.
        T: noise strength (speed^2 / time), ``>= 0``.
        box: cube side ``L`` or sides ``(L1, L2, L3)``, integers ``>= 3``.
        J: alignment strength (1 / time), ``> 0``.
        v0: reference speed, ``> 0``.
        dr: bin width (lattice spacings), ``> 0``.
        pair_jitter: pair-displacement jitter per axis (lattice spacings), ``>= 0``.
        min_pairs_per_bird: see :func:`lattice_correlation_length`.
        dt: Euler time step, ``>= 0``: enters ``<delta^2>`` and so ``g_eff``.

    Returns:
        The dimensionless ratio (float, or array shaped like ``lam``).

    Raises:
        ValueError: on bad arguments.
    """
    kw = dict(J=J, dr=dr, pair_jitter=pair_jitter, min_pairs_per_bird=min_pairs_per_bird)
    ref = massless_correlation_length(box, **kw)
    return marginal_correlation_length(lam, T, box, v0=v0, dt=dt, **kw) / ref


def marginal_speed_shift(
    lam: float,
    T: float,
    box: int | Sequence[int] | None = None,
    *,
    J: float = 1.0,
    v0: float = 1.0,
) -> float:
    """Local shift of the mean speed under marginal control, ``<|v|>/v0 - 1`` (dimensionless).

    The radial marginal force to fourth order is ``-64 lam delta^3 / v0^2 - 160 lam
    delta^4 / v0^3`` (``delta = |v| - v0``); the softer side below ``v0`` lets speeds sag.
    A Gaussian closure of the stationary mean force gives::

        <|v|>/v0 - 1 ~ -2.5 <delta^2> / v0^2,

    with ``<delta^2>`` the local variance of the Hartree field at ``g_eff``
    (:func:`marginal_effective_stiffness`, :func:`lattice_speed_variance` without the
    uniform mode: the uniform mode is the paper's ``P(s)``, which this shift adds to).
    For small ``lam`` it tends to ``-2.5 W tau`` (``tau = T / v0^2``, ``W`` =
    :data:`WATSON_W`): about ``-3 %`` at ``tau = 0.05``, independent of ``N``.

    Model error (measured at ``tau = 0.05``, L = 8, 150 time units after 50): it gives the
    sign and the size to about 25 % (``lam = 1``: -0.019 predicted vs -0.0155 measured;
    ``lam = 0.1``: -0.026 vs -0.029); at small ``lam`` the runs approach their stationary
    value slowly (a cubic restoring force relaxes an offset as a power law).

    Args:
        lam: marginal amplitude (1 / time), ``>= 0``.
        T: noise strength (speed^2 / time), ``>= 0``.
        box: lattice box (integer sides ``>= 3``), or ``None`` for the infinite lattice.
        J: alignment strength (1 / time), ``> 0``.
        v0: reference speed, ``> 0``.

    Returns:
        The relative shift (``0`` for ``lam = 0`` or ``T = 0``).
    """
    lam = _number("lam", lam)
    v0 = _number("v0", v0, strict=True)
    if lam == 0.0 or _number("T", T) == 0.0:
        return 0.0
    geff = float(marginal_effective_stiffness(lam, T, J=J, v0=v0, box=box, uniform_mode=False))
    var = lattice_speed_variance(box, g=geff, J=J, T=T, uniform_mode=False)
    return -2.5 * var / (v0 * v0)


def marginal_drift(
    lam: float,
    T: float,
    box: int | Sequence[int],
    *,
    J: float = 1.0,
    v0: float = 1.0,
) -> float:
    """``<s>/v0 - 1`` of marginal control in a flock on the lattice of ``box`` (dimensionless).

    The mean of the paper's uniform-mode ``P(s)`` at ``N = L1 L2 L3``
    (:func:`flockenv.theory.marginal_mean_speed_moments`) plus the local shift of the
    asymmetric force (:func:`marginal_speed_shift`): the uniform mode pushes ``s`` above
    ``v0`` in small flocks, the shift pulls it below at every ``N``, so the sum need not be
    monotone in ``lam``.

    Args:
        lam: marginal amplitude (1 / time), ``> 0``.
        T: noise strength (speed^2 / time), ``>= 0``.
        box: lattice box (integer sides ``>= 3``).
        J: alignment strength (1 / time), ``> 0``.
        v0: reference speed, ``> 0``.
    """
    from flockenv.theory.marginal import marginal_mean_speed_moments

    sides = _lattice_box(box)
    n = sides[0] * sides[1] * sides[2]
    uniform = float(marginal_mean_speed_moments(n, lam, T, v0)[0]) / v0 - 1.0
    return uniform + marginal_speed_shift(lam, T, sides, J=J, v0=v0)
