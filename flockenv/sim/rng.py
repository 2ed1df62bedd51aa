"""Counter-based Gaussian noise: reproducible whatever the thread count.

Each Gaussian number is a pure function of ``(key, step, particle, component)``,
so the noise a bird receives at a given step does not depend on how particles
are split among threads, on how many steps a call advances, or on whether the
run was checkpointed and resumed. Numba's own ``np.random`` keeps one state per
thread and is not seeded by NumPy, which would break all three properties.

Generator: the SplitMix64 output function (Steele, Lea & Flood 2014) applied to
the 64-bit counter ``key + c * GOLDEN`` with
``c = (step * N + i) * 3 + k`` (``k`` = 0, 1, 2 are three words per particle).
Counters are distinct for every draw of one run as long as
``3 N steps < 2**64`` (``N = 3e5`` particles allow ``2e13`` steps). Words 0 and 1
give two 53-bit uniforms for one Box–Muller pair (two normals); word 2 is split
into two 32-bit uniforms for the third normal (``|z|`` up to 6.8, i.e. tails
truncated at a probability of ``1e-11``).

The Box–Muller angle goes through :func:`sincos2pi`, a branch-free polynomial
``(cos 2 pi u, sin 2 pi u)`` accurate to 1e-15, instead of three libm trigonometric
calls: the noise of a step costs 1.6x less (N = 32768, 2 threads), and it was a third
of the step. (Since the December 2026 speed-ups; the normals differ from the libm ones
by < 3e-15, so trajectories differ from earlier versions in the last bits, not in
distribution.)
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
_S32 = np.uint64(32)
_LOW32 = np.uint64(0xFFFFFFFF)
_THREE = np.uint64(3)
_INV53 = 1.0 / 9007199254740992.0  # 2**-53
_INV32 = 1.0 / 4294967296.0  # 2**-32
_HALF_PI = 0.5 * math.pi
# Taylor coefficients of sin and cos: on |p| <= pi/4 the first omitted terms are
# below 5e-17 (sin, p^17/17!) and 2e-18 (cos, p^18/18!).
_S3, _S5, _S7, _S9 = -1.0 / 6.0, 1.0 / 120.0, -1.0 / 5040.0, 1.0 / 362880.0
_S11C, _S13, _S15 = -1.0 / 39916800.0, 1.0 / 6227020800.0, -1.0 / 1307674368000.0
_C2, _C4, _C6, _C8 = -0.5, 1.0 / 24.0, -1.0 / 720.0, 1.0 / 40320.0
_C10, _C12, _C14, _C16 = (
    -1.0 / 3628800.0,
    1.0 / 479001600.0,
    -1.0 / 87178291200.0,
    1.0 / 20922789888000.0,
)


@njit(cache=True, inline="always")
def splitmix64(x: np.uint64) -> np.uint64:
    """SplitMix64 finaliser: a bijective 64-bit mixer."""
    z = x
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(cache=True, inline="always")
def sincos2pi(u: float):
    """``(cos 2 pi u, sin 2 pi u)`` for ``0 <= u <= 1``, to 1e-15, without branches.

    ``4u`` is split exactly into a quadrant ``q`` and a remainder in ``[-1/2, 1/2]``;
    Taylor polynomials on ``|p| <= pi/4`` give ``(cos p, sin p)``, which the quadrant
    rotates (selects, not jumps: the quadrant of a random angle is unpredictable).
    """
    t = 4.0 * u
    q = math.floor(t + 0.5)
    p = (t - q) * _HALF_PI
    p2 = p * p
    s = p * (
        1.0
        + p2 * (_S3 + p2 * (_S5 + p2 * (_S7 + p2 * (_S9 + p2 * (_S11C + p2 * (_S13 + p2 * _S15))))))
    )
    c = 1.0 + p2 * (
        _C2
        + p2 * (_C4 + p2 * (_C6 + p2 * (_C8 + p2 * (_C10 + p2 * (_C12 + p2 * (_C14 + p2 * _C16))))))
    )
    qm = int(q) & 3
    odd = (qm & 1) == 1
    cq = s if odd else c
    sq = c if odd else s
    cq = -cq if (qm == 1 or qm == 2) else cq
    sq = -sq if qm >= 2 else sq
    return cq, sq


@njit(cache=True, inline="always")
def gaussian3(key: np.uint64, step: np.int64, i: np.int64, n: np.int64):
    """Three independent standard normals for particle ``i`` at ``step``.

    Args:
        key: 64-bit stream key (from the run's seed).
        step: global step counter (0 for the first step of a run).
        i: particle index in ``[0, n)``.
        n: number of particles.

    Returns:
        ``(z0, z1, z2)``, each ``N(0, 1)``.
    """
    c = (np.uint64(step) * np.uint64(n) + np.uint64(i)) * _THREE
    w0 = splitmix64(key + c * _GOLDEN)
    w1 = splitmix64(key + (c + np.uint64(1)) * _GOLDEN)
    w2 = splitmix64(key + (c + np.uint64(2)) * _GOLDEN)
    # 53-bit uniforms in (0, 1): the +0.5 keeps log() finite.
    u0 = (np.float64(w0 >> _S11) + 0.5) * _INV53
    u1 = (np.float64(w1 >> _S11) + 0.5) * _INV53
    r = math.sqrt(-2.0 * math.log(u0))
    c1, s1 = sincos2pi(u1)
    u2 = (np.float64(w2 >> _S32) + 0.5) * _INV32
    u3 = (np.float64(w2 & _LOW32) + 0.5) * _INV32
    c3, _ = sincos2pi(u3)
    z2 = math.sqrt(-2.0 * math.log(u2)) * c3
    return r * c1, r * s1, z2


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
