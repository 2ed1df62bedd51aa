"""Counter-based Gaussian noise: reproducible whatever the thread count.

Each Gaussian number is a pure function of ``(key, step, particle, component)``,
so the noise a bird receives at a given step does not depend on how particles
are split among threads, on how many steps a call advances, or on whether the
run was checkpointed and resumed. Numba's own ``np.random`` keeps one state per
thread and is not seeded by NumPy, which would break all three properties.

Words: the SplitMix64 output function (Steele, Lea & Flood 2014) applied to the
64-bit counter ``key + m * GOLDEN``. Normal ``k`` (0, 1, 2) of particle ``i`` at
``step`` has counter ``m = (step * N + i) * 3 + k``: its first word. The rare draws
that need more words take them from counters ``2**63 + 64 m + t`` (``t`` = 0, 1, ...),
disjoint from every first word. All counters of one run are distinct as long as
``3 N steps < 2**57`` (``N = 3e5`` particles allow ``1.6e11`` steps) and no normal
needs more than 64 extra words (some 31 rejections in a row, each of probability
``1 - sqrt(pi / 2) / (128 v) = 1.2 %``: below ``1e-50``).

Normals: the ziggurat method of Marsaglia & Tsang (J. Stat. Softw. 5(8), 2000) with
128 layers of equal area ``v = 9.91256303526217e-3`` above the tail at
``r = 3.442619855899``, in the exact form that takes the layer index and the
uniform from disjoint bits of a word (Doornik 2005): index = the low 7 bits,
signed uniform ``u`` in ``(-1, 1)`` from the top 53 bits, ``z = u x_i`` accepted at
once when ``|u| < x_{i+1} / x_i`` (97.2 % of draws: one hash, two table reads, a
multiply); otherwise the point is tested against ``exp(-z^2/2)`` with one more
uniform, or, in the base layer, drawn from the tail beyond ``r`` (Marsaglia 1964),
and a rejected point draws a new word. The draw is exact up to the published
digits of ``r`` (the top layer's area is ``v`` to a relative 1e-9, a probability
error near 1e-11): the normals have the standard normal law, tails included (tested
against the CDF, the tail probabilities and a plain-Python twin). Since the December
2026 speed-ups it replaces a Box–Muller transform (two logarithms, two square roots
and two angles per three normals): the noise of a step costs ~6x less, and it was
about a third of the step. The normals, hence trajectories, differ from earlier
versions; their law does not.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_THREE = np.uint64(3)
_INV53 = 1.0 / 9007199254740992.0  # 2**-53
_LOW7 = np.uint64(127)
_RETRY = np.uint64(1 << 63)
_S6 = np.uint64(6)

# Ziggurat tables (Marsaglia & Tsang 2000, 128 layers): x_1 = r, x_128 = 0, and for
# the layers in between the area condition x_i (f(x_{i+1}) - f(x_i)) = v with
# f(x) = exp(-x^2 / 2); x_0 = v / f(r) is the width of the base layer's rectangle
# of the same area v (its part beyond r stands for the tail).
_ZIG_N = 128
_ZIG_R = 3.442619855899
_ZIG_V = 9.91256303526217e-3


def _ziggurat_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x = np.zeros(_ZIG_N + 1)
    f = math.exp(-0.5 * _ZIG_R * _ZIG_R)
    x[0] = _ZIG_V / f
    x[1] = _ZIG_R
    for i in range(2, _ZIG_N):
        x[i] = math.sqrt(-2.0 * math.log(_ZIG_V / x[i - 1] + f))
        f = math.exp(-0.5 * x[i] * x[i])
    fx = np.exp(-0.5 * x * x)
    return x, x[1:] / x[:-1], fx


#: ``x_i`` (129), the fast-acceptance ratios ``x_{i+1} / x_i`` (128) and ``f(x_i)`` (129).
ZIG_X, ZIG_RATIO, ZIG_F = _ziggurat_tables()


@njit(cache=True, inline="always")
def splitmix64(x: np.uint64) -> np.uint64:
    """SplitMix64 finaliser: a bijective 64-bit mixer."""
    z = x
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(cache=True, inline="always")
def _word(key: np.uint64, m: np.uint64) -> np.uint64:
    """The 64-bit word of counter ``m``: SplitMix64 of ``key + m * GOLDEN``."""
    return splitmix64(key + m * _GOLDEN)


@njit(cache=True, inline="always")
def _unit(w: np.uint64) -> float:
    # 53-bit uniform in (0, 1): the +0.5 keeps log() finite.
    return (np.float64(w >> _S11) + 0.5) * _INV53


@njit(cache=True, inline="always")
def _normal_slow(key: np.uint64, m: np.uint64, w: np.uint64) -> float:
    """The ziggurat's rare branches, for the normal of counter ``m`` (first word ``w``).

    Reached when ``w`` is not accepted at once; extra words come from the counters
    ``2**63 + 64 m + t``. Inlined: a call in the per-bird loop made the
    single-threaded step kernels ~3.5x slower, though it is rarely taken.
    """
    base = _RETRY + (m << _S6)
    t = np.uint64(0)
    while True:
        i = np.int64(w & _LOW7)
        u = 2.0 * _unit(w) - 1.0
        if abs(u) < ZIG_RATIO[i]:
            return u * ZIG_X[i]
        if i == 0:
            # Tail beyond r (Marsaglia 1964): x = -ln(U1) / r, accepted if
            # -2 ln(U2) > x^2; the sign is u's.
            while True:
                a = -math.log(_unit(_word(key, base + t))) / _ZIG_R
                b = -math.log(_unit(_word(key, base + t + np.uint64(1))))
                t += np.uint64(2)
                if b + b > a * a:
                    return _ZIG_R + a if u > 0.0 else -(_ZIG_R + a)
        z = u * ZIG_X[i]
        # Under the curve? A uniform height in the layer, [f(x_i), f(x_{i+1})].
        y = _unit(_word(key, base + t))
        t += np.uint64(1)
        if ZIG_F[i] + y * (ZIG_F[i + 1] - ZIG_F[i]) < math.exp(-0.5 * z * z):
            return z
        w = _word(key, base + t)  # rejected: a new point
        t += np.uint64(1)


@njit(cache=True, inline="always")
def normal(key: np.uint64, m: np.uint64) -> float:
    """The standard normal of counter ``m`` (ziggurat; see the module docstring)."""
    w = _word(key, m)
    i = np.int64(w & _LOW7)
    u = 2.0 * _unit(w) - 1.0
    if abs(u) < ZIG_RATIO[i]:
        return u * ZIG_X[i]
    return _normal_slow(key, m, w)


@njit(cache=True, inline="always")
def gaussian3(key: np.uint64, step: np.int64, i: np.int64, n: np.int64):
    """Three independent standard normals for particle ``i`` at ``step``.

    Args:
        key: 64-bit stream key (from the run's seed).
        step: global step counter (0 for the first step of a run).
        i: particle index in ``[0, n)``.
        n: number of particles.

    Returns:
        ``(z0, z1, z2)``, each ``N(0, 1)``: the normals of counters ``3 (step n + i) + k``.
    """
    c = (np.uint64(step) * np.uint64(n) + np.uint64(i)) * _THREE
    return normal(key, c), normal(key, c + np.uint64(1)), normal(key, c + np.uint64(2))


@njit(cache=True)
def gaussian_block(key: np.uint64, step: int, n: int) -> np.ndarray:
    """All ``(n, 3)`` normals of one step (reference/testing helper).

    Args:
        key: stream key.
        step: global step counter.
        n: number of particles.

    Returns:
        ``(n, 3)`` float64 array, identical to what the step kernels draw.
    """
    out = np.empty((n, 3))
    for i in range(n):
        z0, z1, z2 = gaussian3(key, step, i, n)
        out[i, 0] = z0
        out[i, 1] = z1
        out[i, 2] = z2
    return out


def noise_key(seq: np.random.SeedSequence) -> np.uint64:
    """The 64-bit stream key of a ``SeedSequence``.

    Args:
        seq: the noise child of the run's seed sequence.

    Returns:
        The key as ``np.uint64``.
    """
    return np.uint64(seq.generate_state(1, dtype=np.uint64)[0])
