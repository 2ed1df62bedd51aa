"""Pools with fixed numba threads; the parent's NUMBA_NUM_THREADS stays as it was."""

import os

import numba
import pytest

from flockenv.parallel import (
    BLAS_THREAD_VARS,
    JobPool,
    numba_threads_for_children,
    run_jobs,
    set_numba_threads,
    spawn_pool,
)

_ENV_AT_IMPORT = os.environ.get("NUMBA_NUM_THREADS")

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


def _blas_env(_):
    return {name: os.environ.get(name) for name in BLAS_THREAD_VARS}


def test_workers_get_one_blas_thread_each_unless_the_user_set_it(monkeypatch):
    # Unset variables: the workers see the numba count, the parent nothing after.
    for name in BLAS_THREAD_VARS:
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("MKL_NUM_THREADS", "3")  # the user's choice is kept
    with spawn_pool(1, 1) as pool:
        seen = pool.map(_blas_env, [0])[0]
    assert seen == {"OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "3", "OMP_NUM_THREADS": "1"}
    assert "OPENBLAS_NUM_THREADS" not in os.environ and "OMP_NUM_THREADS" not in os.environ
    assert os.environ["MKL_NUM_THREADS"] == "3"


def test_set_numba_threads_clamps_and_returns_the_previous_count():
    start = numba.get_num_threads()
    try:
        prev = set_numba_threads(10**6)
        assert prev == start and numba.get_num_threads() == numba.config.NUMBA_NUM_THREADS
        assert set_numba_threads(0) == numba.config.NUMBA_NUM_THREADS
        assert numba.get_num_threads() == 1
    finally:
        numba.set_num_threads(start)


# ------------------------------------------------------------------ run_jobs / JobPool
def _square(x):
    return x * x


def _fail_on_three(x):
    if x == 3:
        raise ValueError("three")
    return x


def _pid_and_threads(_):
    import numba

    return os.getpid(), numba.get_num_threads()


@pytest.mark.parametrize("workers", [1, 2])
def test_run_jobs_returns_results_in_job_order(workers):
    seen = []
    out = run_jobs(_square, range(7), workers=workers, on_result=lambda i, r: seen.append(i))
    assert out == [x * x for x in range(7)]
    assert sorted(seen) == list(range(7))


def test_run_jobs_in_process_sets_and_restores_the_thread_count():
    start = numba.get_num_threads()
    try:
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        before = numba.get_num_threads()
        out = run_jobs(_pid_and_threads, range(2), workers=1, threads=1)
        assert out == [(os.getpid(), 1)] * 2  # in this process, one thread
        assert numba.get_num_threads() == before
    finally:
        numba.set_num_threads(start)


def test_run_jobs_workers_use_their_own_processes_and_thread_count():
    out = run_jobs(_pid_and_threads, range(4), workers=2, threads=1)
    assert all(pid != os.getpid() and threads == 1 for pid, threads in out)
    assert os.environ.get("NUMBA_NUM_THREADS") == _ENV_AT_IMPORT


@pytest.mark.parametrize("workers", [1, 2])
def test_a_failing_job_raises_in_the_driver(workers):
    with pytest.raises(ValueError, match="three"):
        run_jobs(_fail_on_three, range(6), workers=workers)


@pytest.mark.parametrize("workers", [1, 2])
def test_job_pool_can_return_exceptions(workers):
    with JobPool(workers) as pool:
        res = dict(pool.imap(_fail_on_three, range(5), return_exceptions=True))
    assert [res[i] for i in (0, 1, 2, 4)] == [0, 1, 2, 4]
    assert isinstance(res[3], ValueError)


def test_job_pool_rejects_bad_arguments_and_use_outside_a_with_block():
    with pytest.raises(ValueError, match="workers"):
        JobPool(0)
    with pytest.raises(ValueError, match="threads"):
        JobPool(1, threads=0)
    with pytest.raises(RuntimeError, match="context manager"):
        list(JobPool(1).imap(_square, [1]))


_DRIVER = """
import sys, time
from flockenv.parallel import run_jobs
from tests.unit.test_parallel import _record_pid_and_sleep
if __name__ == "__main__":
    run_jobs(_record_pid_and_sleep, [sys.argv[1]] * 2, workers=2)
"""


def _record_pid_and_sleep(folder):
    import pathlib
    import time

    pathlib.Path(folder, f"{os.getpid()}.pid").write_text("")
    end = time.time() + 60
    while time.time() < end:  # busy, like a worker inside a long run
        sum(range(10_000))


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(") ")[-1].split()[0] != "Z"  # a zombie has exited
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads /proc to find the workers")
def test_workers_die_when_their_driver_is_killed(tmp_path):
    import subprocess
    import sys
    import time
    from pathlib import Path

    script = tmp_path / "driver.py"
    script.write_text(_DRIVER)
    root = Path(__file__).resolve().parents[2]
    proc = subprocess.Popen(
        [sys.executable, str(script), str(tmp_path)],
        cwd=root,
        env={**os.environ, "PYTHONPATH": str(root)},
    )
    deadline = time.time() + 60
    while time.time() < deadline and len(list(tmp_path.glob("*.pid"))) < 2:
        time.sleep(0.05)
    pids = [int(p.stem) for p in tmp_path.glob("*.pid")]
    assert len(pids) == 2 and all(_alive(p) for p in pids)
    proc.kill()  # SIGKILL of the driver alone, not of its process group
    proc.wait()
    deadline = time.time() + 5
    while time.time() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.05)
    assert not any(_alive(p) for p in pids), "a worker outlived its killed driver"


def test_ray_pool_has_the_job_pool_interface():
    # Job functions that every Ray worker can import (a test module may not be on its
    # path): math.sqrt fails on -1; set_numba_threads returns the count the task had.
    import math

    pytest.importorskip("ray")
    from flockenv.parallel import RayPool

    with pytest.raises(RuntimeError, match="context manager"):
        list(RayPool(1).imap(math.sqrt, [1.0]))
    with RayPool(workers=2, threads=1, max_in_flight=2) as pool:
        res = dict(pool.imap(math.sqrt, [0.0, 1.0, 4.0, 9.0, -1.0], return_exceptions=True))
        assert [res[i] for i in range(4)] == [0.0, 1.0, 2.0, 3.0]
        assert "math domain error" in str(res[4])
        with pytest.raises(Exception, match="math domain error"):
            list(pool.imap(math.sqrt, [4.0, -1.0]))
        assert dict(pool.imap(set_numba_threads, [1, 1])) == {0: 1, 1: 1}  # one thread


def test_make_pool_picks_a_backend_and_rejects_what_does_not_fit():
    from flockenv.parallel import RayPool, make_pool

    assert isinstance(make_pool("local", 2), JobPool)
    assert isinstance(make_pool("ray", 2, address="auto"), RayPool)  # nothing starts yet
    with pytest.raises(ValueError, match="backend='dask'"):
        make_pool("dask")
    with pytest.raises(ValueError, match="address='auto' is for backend='ray'"):
        make_pool("local", address="auto")
    with pytest.raises(ValueError, match="workers"):
        make_pool("ray", 0)
