"""Worker processes with a fixed numba thread count (one place for the pitfalls).

Every parallel driver of the project (baseline evaluation, sweeps, law search,
analysis) runs numba kernels in ``spawn``-ed worker processes with
``threads_per_worker`` threads each. Two facts shape how:

* numba's threading layer does not survive a ``fork`` once its threads exist, so
  workers are spawned;
* a spawned worker reads ``NUMBA_NUM_THREADS`` when it imports numba, while the parent
  must never keep a changed value: numba refuses every later parallel call once its
  own threads exist and the variable differs. So the variable is set only while the
  children are being spawned, then restored (:func:`numba_threads_for_children`).

Inside a process, :func:`set_numba_threads` clamps the request to the pool numba was
started with.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import multiprocessing.pool
import os
from collections.abc import Callable, Iterator, Sequence
from typing import Any


def set_numba_threads(threads: int) -> int:
    """Use ``threads`` numba threads in this process (clamped to ``[1, NUMBA_NUM_THREADS]``).

    Returns:
        The previous thread count (to restore it).
    """
    import numba

    before = numba.get_num_threads()
    numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    return before


@contextlib.contextmanager
def numba_threads_for_children(threads: int) -> Iterator[None]:
    """Set ``NUMBA_NUM_THREADS`` for processes spawned inside the block, then restore it.

    Processes must be started inside the block (a ``multiprocessing`` pool starts
    its workers when it is created; a ``ProcessPoolExecutor`` may start them at
    any ``submit``, so keep the whole executor inside).
    """
    before = os.environ.get("NUMBA_NUM_THREADS")
    os.environ["NUMBA_NUM_THREADS"] = str(int(threads))
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("NUMBA_NUM_THREADS", None)
        else:
            os.environ["NUMBA_NUM_THREADS"] = before


def _init_worker(
    threads: int, initializer: Callable[..., Any] | None, initargs: Sequence[Any]
) -> None:
    set_numba_threads(threads)
    if initializer is not None:
        initializer(*initargs)


def spawn_pool(
    workers: int,
    threads: int,
    initializer: Callable[..., Any] | None = None,
    initargs: Sequence[Any] = (),
) -> multiprocessing.pool.Pool:
    """A ``spawn`` pool of ``workers`` processes with ``threads`` numba threads each.

    Args:
        workers: processes.
        threads: numba threads per process.
        initializer: optional extra per-process setup, called after the threads are set.
        initargs: its arguments.
    """
    with numba_threads_for_children(threads):
        return mp.get_context("spawn").Pool(
            int(workers), initializer=_init_worker, initargs=(threads, initializer, tuple(initargs))
        )
