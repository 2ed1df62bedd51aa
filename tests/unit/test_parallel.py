"""Pools with fixed numba threads; the parent's NUMBA_NUM_THREADS stays as it was."""

import os

import numba
import pytest

from flockenv.parallel import numba_threads_for_children, set_numba_threads, spawn_pool

_INIT = {}


def _worker_threads(_):
    import numba

    return numba.get_num_threads(), numba.config.NUMBA_NUM_THREADS, _INIT.get("tag")


def _mark(tag):
    _INIT["tag"] = tag


def test_spawn_pool_sets_worker_threads_and_restores_the_parent_variable():
    before = os.environ.get("NUMBA_NUM_THREADS")
    with spawn_pool(2, 1, initializer=_mark, initargs=("ready",)) as pool:
        assert os.environ.get("NUMBA_NUM_THREADS") == before
        # Every task sees one numba thread and the extra initializer's effect.
        assert pool.map(_worker_threads, range(4)) == [(1, 1, "ready")] * 4


def test_numba_threads_for_children_restores_on_error(monkeypatch):
    monkeypatch.setenv("NUMBA_NUM_THREADS", "2")
    with pytest.raises(RuntimeError), numba_threads_for_children(1):
        assert os.environ["NUMBA_NUM_THREADS"] == "1"
        raise RuntimeError
    assert os.environ["NUMBA_NUM_THREADS"] == "2"
    monkeypatch.delenv("NUMBA_NUM_THREADS")
    with numba_threads_for_children(1):
        pass
    assert "NUMBA_NUM_THREADS" not in os.environ


def test_set_numba_threads_clamps_and_returns_the_previous_count():
    start = numba.get_num_threads()
    try:
        prev = set_numba_threads(10**6)
        assert prev == start and numba.get_num_threads() == numba.config.NUMBA_NUM_THREADS
        assert set_numba_threads(0) == numba.config.NUMBA_NUM_THREADS
        assert numba.get_num_threads() == 1
    finally:
        numba.set_num_threads(start)
