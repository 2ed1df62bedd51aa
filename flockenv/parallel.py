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

Workers die with their driver. A worker started here watches the process that spawned
it: on Linux the kernel sends it ``SIGKILL`` when the driver dies
(``prctl(PR_SET_PDEATHSIG)``, effective even while the worker is inside a long numba
kernel that holds the GIL), and on every platform a daemon thread exits the worker
once its parent process is gone. So ``kill -9`` of a ``flockenv sweep`` /
``evaluate`` / ``search-law`` / ``analyze`` driver leaves no orphan computing and
writing checkpoints, and a rerun never races a leftover worker on the same run.
(``PR_SET_PDEATHSIG`` fires when the *thread* that spawned the worker exits: create
pools in the thread that uses them, as every driver here does.)

:func:`run_jobs` is the one job runner of the project (planner-agnostic: a function
and a list of picklable jobs, a worker count, threads per worker, a progress bar);
:class:`JobPool` is the same pool kept open across several batches (the law search
runs one batch per CMA-ES generation). :class:`RayPool` has :class:`JobPool`'s interface
on Ray tasks, for a cluster (the ES learner's ``backend: ray``); :func:`make_pool` picks
one by name.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing as mp
import multiprocessing.pool
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any

#: Seconds between two checks of the parent by a worker's watcher thread.
PARENT_POLL_S = 0.5


def set_numba_threads(threads: int) -> int:
    """Use ``threads`` numba threads in this process (clamped to ``[1, NUMBA_NUM_THREADS]``).

    Returns:
        The previous thread count (to restore it).
    """
    import numba

    before = numba.get_num_threads()
    numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    return before


#: Thread counts of the BLAS libraries NumPy may link (OpenBLAS, MKL, OpenMP builds):
#: a spawned worker gets its numba thread count for each unless the variable is set.
#: ``workers`` processes each with a BLAS pool as large as the machine oversubscribe
#: the cores: a 1024 x 64 matrix product of the ES ``actor`` family took 11.3 ms with
#: OpenBLAS's default threads against 4.8 ms with one, with other workers running.
BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS")


@contextlib.contextmanager
def numba_threads_for_children(threads: int) -> Iterator[None]:
    """Set ``NUMBA_NUM_THREADS`` for processes spawned inside the block, then restore it.

    The BLAS thread variables (:data:`BLAS_THREAD_VARS`) that are not set in the
    environment are set to the same count for the block too, and removed after it; a
    value the user set is kept.

    Processes must be started inside the block (a ``multiprocessing`` pool starts
    its workers when it is created; a ``ProcessPoolExecutor`` may start them at
    any ``submit``, so keep the whole executor inside).
    """
    before = os.environ.get("NUMBA_NUM_THREADS")
    os.environ["NUMBA_NUM_THREADS"] = str(int(threads))
    blas = [name for name in BLAS_THREAD_VARS if name not in os.environ]
    for name in blas:
        os.environ[name] = str(int(threads))
    try:
        yield
    finally:
        for name in blas:
            os.environ.pop(name, None)
        if before is None:
            os.environ.pop("NUMBA_NUM_THREADS", None)
        else:
            os.environ["NUMBA_NUM_THREADS"] = before


def die_with_parent(parent_pid: int) -> None:
    """Make this process exit when ``parent_pid`` (the process that spawned it) is gone.

    Linux: ``prctl(PR_SET_PDEATHSIG, SIGKILL)``. Everywhere: a daemon thread that polls
    ``os.getppid()`` every :data:`PARENT_POLL_S` seconds and calls ``os._exit(1)`` once
    the parent changed (re-parented to init or a subreaper).
    """
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    if os.getppid() != parent_pid:  # the parent died before the prctl took effect
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(PARENT_POLL_S)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="flockenv-parent-watch", daemon=True).start()


def _init_worker(
    parent_pid: int,
    threads: int,
    initializer: Callable[..., Any] | None,
    initargs: Sequence[Any],
) -> None:
    die_with_parent(parent_pid)
    set_numba_threads(threads)
    if initializer is not None:
        initializer(*initargs)


def worker_initializer(
    threads: int,
    initializer: Callable[..., Any] | None = None,
    initargs: Sequence[Any] = (),
) -> tuple[Callable[..., None], tuple[Any, ...]]:
    """``(initializer, initargs)`` for a pool of this process's workers.

    The workers die with this process (:func:`die_with_parent`), use ``threads`` numba
    threads, then run the optional extra ``initializer(*initargs)``.
    """
    return _init_worker, (os.getpid(), int(threads), initializer, tuple(initargs))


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
    init, args = worker_initializer(threads, initializer, initargs)
    with numba_threads_for_children(threads):
        return mp.get_context("spawn").Pool(int(workers), initializer=init, initargs=args)


def _ping() -> int:
    return os.getpid()


def _pool_size(workers: Any, threads: Any) -> tuple[int, int]:
    """``(workers, threads)`` as integers, each >= 1 (a pool's arguments)."""
    if isinstance(workers, bool) or int(workers) < 1:
        raise ValueError(f"workers={workers!r}: must be an integer >= 1")
    if int(threads) < 1:
        raise ValueError(f"threads={threads!r}: must be an integer >= 1")
    return int(workers), int(threads)


def _in_flight(
    submit: Callable[[Any], Any],
    wait_some: Callable[[list[Any]], Iterable[Any]],
    result: Callable[[Any], Any],
    cancel: Callable[[Any], Any],
    jobs: Iterable[Any],
    max_in_flight: int,
    return_exceptions: bool,
) -> Iterator[tuple[int, Any]]:
    """Keep at most ``max_in_flight`` jobs submitted; yield ``(index, result)`` as they end.

    The loop of :meth:`JobPool.imap` and :meth:`RayPool.imap`: ``submit(job)`` returns a
    handle, ``wait_some(handles)`` the finished ones (at least one), ``result(handle)`` the
    value or raises the job's exception; the handles still running when the consumer
    stops (or a job raised) are ``cancel``-led.
    """
    todo = iter(enumerate(jobs))
    running: dict[Any, int] = {}
    try:
        while True:
            while len(running) < max_in_flight:
                item = next(todo, None)
                if item is None:
                    break
                try:
                    running[submit(item[1])] = item[0]
                except Exception as exc:  # a broken pool refuses new work
                    if not return_exceptions:
                        raise
                    yield item[0], exc
            if not running:
                return
            for handle in wait_some(list(running)):
                i = running.pop(handle)
                try:
                    res = result(handle)
                except Exception as exc:
                    if not return_exceptions:
                        raise
                    res = exc
                yield i, res
    finally:
        for handle in running:
            with contextlib.suppress(Exception):
                cancel(handle)


class JobPool:
    """A pool of ``workers`` spawned processes (or this process) that runs job functions.

    Use as a context manager; :meth:`imap` may be called any number of times::

        with JobPool(workers=2, threads=1) as pool:
            for index, result in pool.imap(fn, jobs):
                ...

    Args:
        workers: processes (>= 1).
        threads: numba threads per process.
        initializer: optional extra per-process setup (``initializer(*initargs)``),
            run after the thread count is set; in-process pools run it here.
        initargs: its arguments.
        in_process: run the jobs in this process, one after the other (default: when
            ``workers == 1``); the numba thread count is set for the block and restored.
        max_in_flight: jobs submitted ahead of the results (default ``2 * workers``), so
            a killed driver leaves little queued work behind.

    Worker processes die with this process (module docstring). A job that raises
    re-raises in :meth:`imap` (the rest are cancelled); a worker that crashes raises
    ``concurrent.futures.process.BrokenProcessPool``.
    """

    def __init__(
        self,
        workers: int = 1,
        threads: int = 1,
        initializer: Callable[..., Any] | None = None,
        initargs: Sequence[Any] = (),
        in_process: bool | None = None,
        max_in_flight: int | None = None,
    ) -> None:
        self.workers, self.threads = _pool_size(workers, threads)
        self.initializer = initializer
        self.initargs = tuple(initargs)
        self.in_process = self.workers == 1 if in_process is None else bool(in_process)
        self.max_in_flight = int(max_in_flight or 2 * self.workers)
        self._executor: ProcessPoolExecutor | None = None
        self._threads_before: int | None = None
        self._open = False

    def __enter__(self) -> JobPool:
        if self.in_process:
            self._threads_before = set_numba_threads(self.threads)
            if self.initializer is not None:
                self.initializer(*self.initargs)
        else:
            init, args = worker_initializer(self.threads, self.initializer, self.initargs)
            # Spawn every worker now, inside the block: the parent's NUMBA_NUM_THREADS is
            # changed only while children start (one ping per worker starts them all).
            with numba_threads_for_children(self.threads):
                self._executor = ProcessPoolExecutor(
                    max_workers=self.workers,
                    mp_context=mp.get_context("spawn"),
                    initializer=init,
                    initargs=args,
                )
                pings = [self._executor.submit(_ping) for _ in range(self.workers)]
                wait(pings)
            for f in pings:
                f.result()  # a worker that failed to start raises here
        self._open = True
        return self

    def __exit__(self, exc_type: Any, *exc: Any) -> None:
        self._open = False
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=exc_type is not None)
            self._executor = None
        if self._threads_before is not None:
            set_numba_threads(self._threads_before)
            self._threads_before = None

    def imap(
        self, fn: Callable[[Any], Any], jobs: Iterable[Any], return_exceptions: bool = False
    ) -> Iterator[tuple[int, Any]]:
        """Run ``fn(job)`` for every job; yield ``(index in jobs, result)`` as they finish.

        In-process pools yield in job order; process pools in completion order.

        Args:
            fn: a picklable (module-level) function of one job.
            jobs: picklable jobs (consumed lazily, at most ``max_in_flight`` ahead).
            return_exceptions: yield a job's exception (also a crashed worker's
                ``BrokenProcessPool``) as its result instead of raising it.
        """
        if not self._open:
            raise RuntimeError("JobPool: use it as a context manager (with JobPool(...))")
        if self._executor is None:
            for i, job in enumerate(jobs):
                try:
                    res = fn(job)
                except Exception as exc:
                    if not return_exceptions:
                        raise
                    res = exc
                yield i, res
            return
        executor = self._executor
        yield from _in_flight(
            lambda job: executor.submit(fn, job),
            lambda futs: wait(futs, return_when=FIRST_COMPLETED)[0],
            Future.result,
            Future.cancel,
            jobs,
            self.max_in_flight,
            return_exceptions,
        )


#: Pools by backend name (:func:`make_pool`).
POOL_BACKENDS = ("local", "ray")


def ray_init_kwargs(address: str | None, num_cpus: int | None, threads: int) -> dict[str, Any]:
    """The ``ray.init`` arguments of a driver that starts or joins Ray for numba workers.

    Args:
        address: ``None`` starts a local instance; ``"auto"``, ``"host:6379"`` or
            ``"ray://host:10001"`` joins a cluster.
        num_cpus: CPUs of a local instance (ignored when joining).
        threads: numba (and BLAS) threads of each task: the workers' environment gets
            ``NUMBA_NUM_THREADS`` and the :data:`BLAS_THREAD_VARS` (a Ray worker, like a
            spawned one, would otherwise start a pool as large as its node).
    """
    kwargs: dict[str, Any] = {"ignore_reinit_error": True, "log_to_driver": False}
    if address:
        kwargs["address"] = address
    else:
        kwargs["include_dashboard"] = False  # a local instance for one driver needs none
        if num_cpus:
            kwargs["num_cpus"] = int(num_cpus)
    env = {name: str(int(threads)) for name in ("NUMBA_NUM_THREADS", *BLAS_THREAD_VARS)}
    kwargs["runtime_env"] = {"env_vars": env}
    return kwargs


def _ray_task(fn: Callable[[Any], Any], threads: int, job: Any) -> Any:
    set_numba_threads(threads)
    return fn(job)


class RayPool:
    """:class:`JobPool`'s interface on Ray tasks: the same job functions on a cluster.

    Use as a context manager; :meth:`imap` may be called any number of times::

        with RayPool(address="auto", threads=1) as pool:
            for index, result in pool.imap(fn, jobs):
                ...

    Args:
        workers: CPUs of a Ray instance started here (``address=None``), and the default
            number of tasks in flight.
        threads: numba threads per task (each task asks Ray for that many CPUs).
        address: ``None`` starts a local instance of ``workers`` CPUs; ``"auto"`` /
            ``"host:6379"`` / ``"ray://host:10001"`` joins a running cluster (the nodes
            need the same checkout and environment: jobs are pickled by reference to
            their module-level functions).
        max_in_flight: tasks submitted ahead of the results (default ``2 * workers``; on
            a cluster, set it to about twice the cluster's CPUs).

    A task computes exactly what the same job computes in a :class:`JobPool` worker
    (the same function of the same picklable job, the same thread count), so results
    do not depend on the backend. If Ray was already initialised by the caller it is
    used as it is and left running; otherwise it is started (or joined) on entry and
    shut down on exit. Ray is imported lazily: ``pip install 'flockenv[distributed]'``.
    """

    def __init__(
        self,
        workers: int = 1,
        threads: int = 1,
        address: str | None = None,
        max_in_flight: int | None = None,
    ) -> None:
        self.workers, self.threads = _pool_size(workers, threads)
        self.address = address
        self.max_in_flight = int(max_in_flight or 2 * self.workers)
        self._ray: Any = None
        self._task: Any = None
        self._started_here = False

    def __enter__(self) -> RayPool:
        try:
            import ray
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise RuntimeError(
                "the ray backend needs Ray: pip install 'flockenv[distributed]' (ray>=2.9)"
            ) from exc
        self._started_here = not ray.is_initialized()
        if self._started_here:
            ray.init(**ray_init_kwargs(self.address, self.workers, self.threads))
        self._ray = ray
        self._task = ray.remote(num_cpus=self.threads, max_retries=2)(_ray_task)
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._ray is not None and self._started_here:
            self._ray.shutdown()
        self._ray = self._task = None

    def imap(
        self, fn: Callable[[Any], Any], jobs: Iterable[Any], return_exceptions: bool = False
    ) -> Iterator[tuple[int, Any]]:
        """Run ``fn(job)`` for every job as a Ray task; yield ``(index, result)`` as they finish.

        Args and exceptions as :meth:`JobPool.imap` (a lost worker or node raises Ray's
        error, or yields it with ``return_exceptions``).
        """
        if self._ray is None:
            raise RuntimeError("RayPool: use it as a context manager (with RayPool(...))")
        ray, task, threads = self._ray, self._task, self.threads
        yield from _in_flight(
            lambda job: task.remote(fn, threads, job),
            lambda refs: ray.wait(refs, num_returns=1)[0],
            ray.get,
            ray.cancel,
            jobs,
            self.max_in_flight,
            return_exceptions,
        )


def check_backend(backend: str, address: str | None = None) -> None:
    """Raise ``ValueError`` unless ``backend`` is a pool backend and ``address`` fits it.

    Raises:
        ValueError: an unknown backend, or an ``address`` for the local one.
    """
    if backend not in POOL_BACKENDS:
        raise ValueError(f"backend={backend!r}: choose one of {list(POOL_BACKENDS)}")
    if address and backend != "ray":
        raise ValueError(f"address={address!r} is for backend='ray' (backend is {backend!r})")


def make_pool(
    backend: str = "local",
    workers: int = 1,
    threads: int = 1,
    address: str | None = None,
) -> JobPool | RayPool:
    """A :class:`JobPool` (``"local"``) or a :class:`RayPool` (``"ray"``).

    Raises:
        ValueError: :func:`check_backend`'s.
    """
    check_backend(backend, address)
    if backend == "ray":
        return RayPool(workers, threads, address=address)
    return JobPool(workers, threads)


def run_jobs(
    fn: Callable[[Any], Any],
    jobs: Sequence[Any],
    workers: int = 1,
    threads: int = 1,
    progress: bool = False,
    desc: str = "jobs",
    initializer: Callable[..., Any] | None = None,
    initargs: Sequence[Any] = (),
    on_result: Callable[[int, Any], Any] | None = None,
    in_process: bool | None = None,
) -> list[Any]:
    """Run ``fn`` on every job in a :class:`JobPool`; return the results in job order.

    Args:
        fn: a picklable (module-level) function of one job.
        jobs: picklable jobs.
        workers: processes; 1 runs in this process unless ``in_process=False``.
        threads: numba threads per process.
        progress: a tqdm bar on stderr (one tick per job), drawn only when stderr is a
            terminal or ``FLOCKENV_PROGRESS=1`` (:func:`flockenv.io.progress_enabled`).
        desc: the bar's label.
        initializer, initargs: extra per-process setup (:class:`JobPool`).
        on_result: called in this process as ``on_result(index, result)`` when each job
            finishes (completion order), e.g. to log it; a returned string becomes the
            bar's postfix.
        in_process: see :class:`JobPool`.

    Returns:
        ``[fn(job) for job in jobs]``, computed in parallel.
    """
    from tqdm import tqdm

    from flockenv.io import progress_enabled

    jobs = list(jobs)
    results: list[Any] = [None] * len(jobs)
    bar = tqdm(
        total=len(jobs),
        desc=desc,
        unit="job",
        disable=not progress_enabled(progress),
        file=sys.stderr,
    )
    try:
        with JobPool(workers, threads, initializer, initargs, in_process=in_process) as pool:
            for i, res in pool.imap(fn, jobs):
                results[i] = res
                if on_result is not None:
                    text = on_result(i, res)
                    if isinstance(text, str):
                        bar.set_postfix_str(text)
                bar.update(1)
    finally:
        bar.close()
    return results
