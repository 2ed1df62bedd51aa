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
_TWO_PI = 2.0 * math.pi
_INV53 = 1.0 / 9007199254740992.0  # 2**-53
_INV32 = 1.0 / 4294967296.0  # 2**-32


@njit(cache=True, inline="always")
def splitmix64(x: np.uint64) -> np.uint64:
    """SplitMix64 finaliser: a bijective 64-bit mixer."""
    z = x
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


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
    th = _TWO_PI * u1
    u2 = (np.float64(w2 >> _S32) + 0.5) * _INV32
    u3 = (np.float64(w2 & _LOW32) + 0.5) * _INV32
    z2 = math.sqrt(-2.0 * math.log(u2)) * math.cos(_TWO_PI * u3)
    return r * math.cos(th), r * math.sin(th), z2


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
