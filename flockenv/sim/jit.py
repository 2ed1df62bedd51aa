"""Compile one kernel body twice: multi-threaded and single-threaded.

Loops written with :func:`numba.prange` run on threads under ``parallel=True`` and
as a plain ``range`` without it, so one Python body gives both the kernel for large
flocks and the one for small flocks (tens of birds), where starting the thread pool
costs more than the loop. Both compilations execute the same floating-point
operations in the same order per bird, hence return bitwise-equal results; the
tests check it for every kernel built here.
"""

from __future__ import annotations

import types
from collections.abc import Callable

from numba import njit


def parallel_and_serial(body: Callable, serial_name: str) -> tuple[Callable, Callable]:
    """``(njit(parallel=True)(body), njit(body))``, both cached on disk, NumPy error model.

    Numba's on-disk cache names a kernel by its module, ``__qualname__`` and first
    line, and its index does not record the ``parallel`` flag: two dispatchers of one
    function would load each other's machine code. The serial one is therefore
    compiled from a copy of ``body`` renamed ``serial_name``, which gets its own
    cache files.

    Args:
        body: a plain Python function that numba can compile (``prange`` loops
            allowed, reductions as for ``parallel=True``).
        serial_name: name (and ``__qualname__``) of the serial compilation, e.g.
            ``"step_csr_serial"``; the caller binds it to that module-level name.

    Returns:
        ``(parallel, serial)`` numba dispatchers.
    """
    # NumPy's error model (a float division by zero gives inf or nan instead of raising
    # ZeroDivisionError) for both: what the parallel loops use anyway, so the two
    # compilations share one semantics; and under Python's model the serial loops ran
    # ~3x slower (the step at N = 32768: 250 vs 87 ns per bird on one thread).
    parallel = njit(cache=True, parallel=True, error_model="numpy")(body)
    clone = types.FunctionType(
        body.__code__, body.__globals__, serial_name, body.__defaults__, body.__closure__
    )
    clone.__qualname__ = serial_name
    clone.__module__ = body.__module__
    clone.__kwdefaults__ = body.__kwdefaults__
    clone.__doc__ = (
        f"Single-threaded compilation of :func:`{body.__name__}` (same body, ``prange`` "
        "runs as ``range``; bitwise-equal results)."
    )
    serial = njit(cache=True, error_model="numpy")(clone)
    return parallel, serial
