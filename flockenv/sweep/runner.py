"""Run the points of a sweep with a backend: ``local`` (process pool) or ``ray``.

Each point is one :func:`flockenv.simulate.simulate` call in a worker. The worker writes
the result file (atomically) and the per-run log; the driver, alone, appends index lines
(see :mod:`flockenv.sweep.store` for why that makes the sweep kill-safe). Rerunning a
sweep skips indexed runs, indexes finished-but-unindexed ones without recomputing, and
resumes interrupted runs from their checkpoints (bitwise identical to an uninterrupted
run, because the noise is a function of the step counter).

Threads: each worker runs numba with ``threads_per_worker`` threads (default 1), set
through ``NUMBA_NUM_THREADS`` before the worker imports numba (:mod:`flockenv.parallel`,
whose workers also die with the driver). On 2 cores, two
single-threaded workers beat one two-threaded run for N below a few thousand birds.

Stopping (``run_sweep(..., handle_signals=True)``, what ``flockenv sweep`` does): SIGINT
(Ctrl-C) or SIGTERM makes the driver stop submitting, forward SIGINT to its pool workers
and wait for the runs in flight. A worker's ``simulate`` writes a checkpoint at its next
sample and stops (the run resumes next time); a worker asked to stop starts no queued run;
a run that completes meanwhile is indexed. Then every point whose result file is complete
but not indexed is indexed (``Store.is_finished``), and :class:`SweepReport` says the sweep
stopped (``stopped_by``). Pool workers never raise ``KeyboardInterrupt`` (SIGINT only
sets their stop flag), and SIGINT is blocked while they start, so a Ctrl-C at any moment
prints no worker traceback.
"""

from __future__ import annotations

import contextlib
import io
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable
from concurrent.futures import BrokenExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from flockenv.io import progress_enabled
from flockenv.parallel import JobPool, ray_init_kwargs, set_numba_threads
from flockenv.sweep.grid import RunPoint, SweepSpec, run_identity
from flockenv.sweep.store import Store, make_entry

BACKENDS = ("local", "ray")


@dataclass
class SweepReport:
    """What a sweep call did.

    Attributes:
        total: points in the sweep.
        skipped: already indexed before this call.
        ran: runs computed (or resumed) by this call.
        reindexed: finished results found without an index line (indexed, not recomputed).
        failed: ``{run_id: error message}``.
        wall_s: wall time of the call (s).
        interrupted: runs stopped (checkpointed) or not started because the sweep was
            stopping; they resume on the next call.
        stopped_by: the signal that stopped the sweep (``None``: it ran to the end).
        finished: points of the sweep in the index when the call returned.
    """

    total: int = 0
    skipped: int = 0
    ran: int = 0
    reindexed: int = 0
    failed: dict[str, str] | None = None
    wall_s: float = 0.0
    interrupted: list[str] = field(default_factory=list)
    stopped_by: int | None = None
    finished: int = 0

    @property
    def ok(self) -> bool:
        """No run failed."""
        return not self.failed

    @property
    def stopped(self) -> bool:
        """The sweep was stopped by a signal before every run was done."""
        return self.stopped_by is not None

    @property
    def remaining(self) -> int:
        """Points of the sweep not in the index (to run on the next call)."""
        return self.total - self.finished


def _set_threads(threads: int) -> None:
    if "numba" in sys.modules:
        # Already imported (in-process run, or a reused worker): numba refuses a
        # changed NUMBA_NUM_THREADS once its threads exist, so only set the count.
        set_numba_threads(threads)
    else:
        os.environ["NUMBA_NUM_THREADS"] = str(threads)


# --------------------------------------------------------------------------- stopping
class _StopState:
    """This process's stop request (one per process: the driver, or one pool worker).

    Attributes:
        armed: SIGINT/SIGTERM are handled here as "stop the sweep" (a driver inside
            ``run_sweep(handle_signals=True)``, or a pool worker of :class:`LocalBackend`).
        signum: the first signal that asked to stop (``None``: no request).
    """

    def __init__(self) -> None:
        self.armed = False
        self.signum: int | None = None

    @property
    def requested(self) -> bool:
        return self.armed and self.signum is not None

    def request(self, signum: int) -> None:
        if self.armed and self.signum is None:
            self.signum = int(signum)


_STOP = _StopState()

#: Seconds between the SIGINTs a process sends itself while a run ignores a stop request.
_NUDGE_S = 0.25


def _forward_sigint() -> None:
    """Send SIGINT to this process's ``multiprocessing`` children (the pool workers)."""
    import multiprocessing

    for child in multiprocessing.active_children():
        with contextlib.suppress(OSError, TypeError):
            os.kill(child.pid, signal.SIGINT)


def _on_worker_signal(signum: int, frame: Any) -> None:
    _STOP.request(signum)


def _init_sweep_worker() -> None:
    """Pool-worker setup: SIGINT sets the stop flag (no ``KeyboardInterrupt``), then unblock it.

    The driver starts the workers with SIGINT blocked (:func:`_sigint_blocked`), so a Ctrl-C
    that arrives while a worker starts stays pending until this handler exists.
    """
    _STOP.armed = True
    _STOP.signum = None
    signal.signal(signal.SIGINT, _on_worker_signal)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


@contextlib.contextmanager
def _sigint_blocked(active: bool = True) -> Any:
    """Block SIGINT in this thread for the block: processes spawned inside inherit the mask.

    (CPython protects its resource tracker the same way, bpo-33613; it is started first
    because starting it *unblocks* SIGINT in the caller.)
    """
    if not active or not hasattr(signal, "pthread_sigmask"):
        yield
        return
    with contextlib.suppress(Exception):
        from multiprocessing import resource_tracker

        resource_tracker.ensure_running()
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


@contextlib.contextmanager
def _stop_on_signals() -> Any:
    """Driver: SIGINT/SIGTERM request a stop instead of raising (forwarded to workers as SIGINT).

    Yields ``True`` if the handlers are installed (main thread only), else ``False``.
    """
    if threading.current_thread() is not threading.main_thread():
        yield False
        return

    def handler(signum: int, frame: Any) -> None:
        _STOP.request(signum)
        _forward_sigint()

    old = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    _STOP.signum = None
    _STOP.armed = True
    try:
        for sig in old:
            signal.signal(sig, handler)
        yield True
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
        _STOP.armed = False
        _STOP.signum = None


@contextlib.contextmanager
def _nudge_while_stopping() -> Any:
    """While the block runs, SIGINT this process every :data:`_NUDGE_S` s once a stop is requested.

    A stop request that arrived just before ``simulate`` installed its own SIGINT handler
    would otherwise go unseen and the run would go on to its end; the nudges reach the
    handler as soon as it exists (``simulate`` checkpoints and raises ``RunInterrupted``).
    """
    if not _STOP.armed:
        yield
        return
    done = threading.Event()

    def nudge() -> None:
        while not done.wait(_NUDGE_S):
            if _STOP.requested:
                with contextlib.suppress(OSError):
                    os.kill(os.getpid(), signal.SIGINT)

    t = threading.Thread(target=nudge, name="flockenv-sweep-stop", daemon=True)
    t.start()
    try:
        yield
    finally:
        done.set()
        t.join()


def run_point_task(
    sim: dict[str, Any], run: dict[str, Any], log_path: str, threads: int = 1
) -> dict[str, Any]:
    """Worker body: run (or resume, or find finished) one point, logging to ``log_path``.

    Args:
        sim: ``SimConfig.to_dict()`` of the point.
        run: ``asdict(RunConfig)`` of the point (``output`` in the store).
        log_path: per-run log file (appended to, so resumed runs keep their history).
        threads: numba threads for this run.

    Returns:
        ``{"ok": True, "meta": ..., "summary": ..., "wall_s": ...}`` or
        ``{"ok": False, "error": "..."}``; never raises (the driver records the failure).
        A run stopped by a signal (checkpoint written) or not started because this
        process was asked to stop also has ``"interrupted": True``.
    """
    if _STOP.requested:
        return {"ok": False, "interrupted": True, "error": "not started: the sweep is stopping"}
    _set_threads(threads)
    from flockenv.config import dataclass_from_dict
    from flockenv.sim import SimConfig
    from flockenv.simulate import (
        RunConfig,
        RunInterrupted,
        checkpoint_path,
        load_result,
        read_meta,
        simulate,
        summarize,
    )

    Path(log_path).parent.mkdir(parents=True, exist_ok=True)
    started = time.time()
    with open(log_path, "a") as log:

        def say(msg: str) -> None:
            log.write(f"[{time.strftime('%Y-%m-%d %H:%M:%S')} pid={os.getpid()}] {msg}\n")
            log.flush()

        try:
            sim_cfg = SimConfig.from_dict(sim)
            run_cfg = dataclass_from_dict(RunConfig, run)
            resumed = checkpoint_path(run_cfg.output).exists()
            say(
                f"start N={sim_cfg.N} control={sim_cfg.control} steps={run_cfg.steps}"
                f"+{run_cfg.thermalize} threads={threads}"
                + (" (resuming from checkpoint)" if resumed else "")
            )
            buf = io.StringIO()
            with (
                _nudge_while_stopping(),
                contextlib.redirect_stdout(buf),
                contextlib.redirect_stderr(buf),
            ):
                path = simulate(sim_cfg, run_cfg, progress=False)
            if buf.getvalue():
                log.write(buf.getvalue())
            summary = summarize(load_result(path))
            wall = time.time() - started
            say(f"done in {wall:.1f} s: " + " ".join(f"{k}={v:.5g}" for k, v in summary.items()))
            return {"ok": True, "meta": read_meta(path), "summary": summary, "wall_s": wall}
        except RunInterrupted as exc:  # a signal: checkpoint written, the run resumes later
            say(f"interrupted: {exc}")
            _STOP.request(signal.SIGINT)  # start no other run here (if this process is armed)
            return {"ok": False, "interrupted": True, "error": f"{type(exc).__name__}: {exc}"}
        except BaseException as exc:  # noqa: BLE001 - report every failure to the driver
            say("FAILED\n" + traceback.format_exc())
            if isinstance(exc, KeyboardInterrupt | SystemExit):
                raise
            return {"ok": False, "error": f"{type(exc).__name__}: {exc}"}


def _args(point: RunPoint, store: Store, threads: int) -> tuple[Any, ...]:
    return (point.sim.to_dict(), asdict(point.run), str(store.log_path(point.run_id)), threads)


class _Backend:
    """Submit tasks, yield ``(point, result)`` as they complete.

    ``should_stop()`` turning true asks the backend to submit nothing more (and to stop the
    runs in flight if it can); it still yields the results that come back.
    """

    def run(
        self,
        points: list[RunPoint],
        store: Store,
        threads: int,
        should_stop: Callable[[], bool] | None = None,
    ) -> Iterable[tuple[RunPoint, dict[str, Any]]]:  # pragma: no cover - interface
        raise NotImplementedError


def _never() -> bool:
    return False


def _run_point_args(args: tuple[Any, ...]) -> dict[str, Any]:
    return run_point_task(*args)


class LocalBackend(_Backend):
    """A :class:`~flockenv.parallel.JobPool` of ``workers`` processes (``workers=0``: in-process).

    Spawned workers (see :mod:`flockenv.parallel`) use ``threads`` numba threads and die
    with the driver, so a killed sweep leaves no orphan writing checkpoints. At most
    ``2 * workers`` tasks are in flight so a kill loses no queued work; a crashed worker
    fails its run (and the runs still in flight) instead of the sweep. Workers turn SIGINT
    into a stop flag (module doc); once ``should_stop()`` is true no task is submitted.
    """

    def __init__(self, workers: int = 1) -> None:
        self.workers = max(0, int(workers))

    def run(self, points, store, threads, should_stop=None):  # noqa: D102
        points = list(points)
        stop = should_stop or _never
        in_process = self.workers == 0
        pool = JobPool(
            max(1, self.workers),
            threads,
            initializer=None if in_process else _init_sweep_worker,
            in_process=in_process,
        )

        def tasks():
            for p in points:
                if stop():
                    return
                yield _args(p, store, threads)

        with contextlib.ExitStack() as stack:
            with _sigint_blocked(not in_process):  # workers inherit the mask (module doc)
                stack.enter_context(pool)
            try:
                for i, res in pool.imap(_run_point_args, tasks(), return_exceptions=True):
                    if isinstance(res, BaseException):  # a crashed worker process
                        res = {"ok": False, "error": f"{type(res).__name__}: {res}"}
                    yield points[i], res
            except KeyboardInterrupt:
                # A driver without handlers (library use): stop the workers' runs at their
                # next checkpoint instead of waiting for them to end in the pool's shutdown.
                _forward_sigint()
                raise


class RayBackend(_Backend):
    """Ray core tasks, one CPU each (times ``threads``).

    Args:
        address: ``None`` starts a local Ray instance with ``num_cpus`` CPUs; ``"auto"`` or
            ``"ray://host:10001"`` / ``"host:6379"`` joins an existing cluster.
        num_cpus: CPUs of a local instance (ignored when joining a cluster).

    The store directory must be visible at the same path on every node (a shared file
    system): workers write result files and logs there, and resume from checkpoints there.
    Ray is imported lazily; install it with ``pip install flockenv[distributed]``.
    """

    def __init__(self, address: str | None = None, num_cpus: int | None = None) -> None:
        self.address = address
        self.num_cpus = num_cpus

    def run(self, points, store, threads, should_stop=None):  # noqa: D102
        stop = should_stop or _never
        try:
            import ray
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise RuntimeError(
                "the ray backend needs Ray: pip install 'flockenv[distributed]' (ray>=2.9)"
            ) from exc
        started_here = not ray.is_initialized()
        if started_here:
            # Workers inherit the thread counts through the runtime environment.
            kwargs = ray_init_kwargs(self.address, self.num_cpus, threads)
            term = signal.getsignal(signal.SIGTERM)
            ray.init(**kwargs)
            if _STOP.armed and threading.current_thread() is threading.main_thread():
                signal.signal(signal.SIGTERM, term)  # ray.init replaces it with sys.exit
        try:
            task = ray.remote(num_cpus=threads, max_retries=2)(run_point_task)
            refs = {task.remote(*_args(p, store, threads)): p for p in points}
            pending = list(refs)
            cancelled = False
            while pending:
                if stop() and not cancelled:
                    # Queued tasks never start; a running one is interrupted (simulate then
                    # checkpoints) or finishes first, and is indexed.
                    for ref in pending:
                        with contextlib.suppress(Exception):
                            ray.cancel(ref)
                    cancelled = True
                done, pending = ray.wait(pending, num_returns=1, timeout=0.5)
                for ref in done:
                    try:
                        res = ray.get(ref)
                    except Exception as exc:  # noqa: BLE001 - a lost worker or node
                        res = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
                        if cancelled:
                            res["interrupted"] = True
                    yield refs[ref], res
        finally:
            if started_here:
                ray.shutdown()


def make_backend(name: str, *, workers: int = 1, address: str | None = None) -> _Backend:
    """Backend by name (``local`` or ``ray``)."""
    if name == "local":
        return LocalBackend(workers)
    if name == "ray":
        return RayBackend(address=address, num_cpus=workers if not address else None)
    raise ValueError(f"backend {name!r}: choose one of {BACKENDS}")


def _run_backend(be: _Backend, points, store, threads, should_stop):
    """``be.run(...)``, passing ``should_stop`` only to backends that take it (older ones)."""
    import inspect

    try:
        takes = "should_stop" in inspect.signature(be.run).parameters
    except (TypeError, ValueError):  # pragma: no cover - builtins without a signature
        takes = False
    if takes:
        return be.run(points, store, threads, should_stop=should_stop)
    return be.run(points, store, threads)


def _entry_from_file(p: RunPoint, store: Store) -> dict[str, Any]:
    """The index line of a point from its (complete) result file alone."""
    from flockenv.simulate import load_result, read_meta, summarize

    path = store.result_path(p.run_id)
    meta = read_meta(path)
    return make_entry(
        p.run_id,
        meta,
        params=p.params,
        path=path,
        root=store.root,
        summary=summarize(load_result(path)),
        wall_s=meta.get("wall_seconds_last_segment"),
    )


def index_finished(store: Store, points: Iterable[RunPoint]) -> int:
    """Index the points whose result file is complete but that have no index line.

    Such a result exists after a kill between the result and its index line, or when a
    worker completed it while the driver was stopping. Result files appear atomically, so a
    half-written one is never seen (it is a temporary file, or absent).

    Returns:
        Number of lines appended.
    """
    indexed = store.entries()
    n = 0
    for p in points:
        if p.run_id in indexed or not store.is_finished(p.run_id, run_identity(p.sim, p.run)):
            continue
        n += bool(store.append(_entry_from_file(p, store)))
    return n


def run_sweep(
    spec: SweepSpec,
    *,
    backend: str | _Backend = "local",
    workers: int = 1,
    address: str | None = None,
    threads_per_worker: int = 1,
    progress: bool = True,
    on_result: Callable[[RunPoint, dict[str, Any]], None] | None = None,
    handle_signals: bool = False,
) -> SweepReport:
    """Run every point of a sweep that is not yet in its store's index.

    Args:
        spec: the expanded sweep.
        backend: ``"local"``, ``"ray"`` or a backend instance.
        workers: local processes (``0`` = in the driver process), or CPUs of a local Ray.
        address: Ray cluster address (ray backend only).
        threads_per_worker: numba threads per run.
        progress: a tqdm bar over runs (stderr).
        on_result: called in the driver after each finished or failed run.
        handle_signals: stop cleanly on SIGINT/SIGTERM (module doc) and return a report
            with ``stopped_by`` set, instead of raising ``KeyboardInterrupt``. Only in the
            main thread (ignored elsewhere); it forwards SIGINT to every
            ``multiprocessing`` child of this process, so use it where the pool's workers
            are the only ones (``flockenv sweep`` does).

    Returns:
        A :class:`SweepReport`. Without ``handle_signals`` a ``KeyboardInterrupt`` still
        propagates, after the runs finished so far are indexed.
    """
    t0 = time.time()
    store = Store(spec.store)
    store.root.mkdir(parents=True, exist_ok=True)
    report = SweepReport(total=len(spec.points), failed={})
    guard = _stop_on_signals() if handle_signals else contextlib.nullcontext(False)
    with guard as armed:

        def stopping() -> bool:
            return bool(armed) and _STOP.requested

        indexed = store.entries()
        todo: list[RunPoint] = []
        for p in spec.points:
            if p.run_id in indexed:
                report.skipped += 1
            elif store.is_finished(p.run_id, run_identity(p.sim, p.run)):
                # Finished before a kill, never indexed: index it without recomputing.
                store.append(_entry_from_file(p, store))
                report.reindexed += 1
            else:
                todo.append(p)
        # Longest runs first: the pool stays busy at the end of the sweep.
        todo.sort(key=lambda p: -p.sim.N * (p.run.steps + p.run.thermalize))
        be = (
            backend
            if isinstance(backend, _Backend)
            else make_backend(backend, workers=workers, address=address)
        )
        from tqdm.auto import tqdm

        bar = tqdm(
            total=report.total,
            initial=report.skipped + report.reindexed,
            disable=not progress_enabled(progress),
            unit="run",
            desc=spec.name,
            dynamic_ncols=True,
        )
        try:
            with bar:
                for p, res in _run_backend(be, todo, store, threads_per_worker, stopping):
                    if res.get("ok"):
                        path = store.result_path(p.run_id)
                        store.append(
                            make_entry(
                                p.run_id,
                                res["meta"],
                                params=p.params,
                                path=path,
                                root=store.root,
                                summary=res.get("summary"),
                                wall_s=res.get("wall_s"),
                            )
                        )
                        report.ran += 1
                        bar.update(1)
                    elif armed and (
                        res.get("interrupted")
                        or (stopping() and str(res.get("error")).startswith("BrokenProcessPool"))
                    ):
                        # Stopped by a signal (also one sent to a worker alone, or a SIGTERM
                        # to the process group that killed an idle worker): the sweep stops
                        # too, and the run resumes from its checkpoint next time.
                        if not _STOP.requested:
                            _STOP.request(signal.SIGINT)
                            _forward_sigint()
                        report.interrupted.append(p.run_id)
                    else:
                        report.failed[p.run_id] = res.get("error", "unknown error")
                        bar.write(
                            f"run {p.run_id} failed: {report.failed[p.run_id]} "
                            f"(log: {store.log_path(p.run_id)})"
                        )
                        bar.update(1)
                    if on_result is not None:
                        on_result(p, res)
        except KeyboardInterrupt:
            report.reindexed += index_finished(store, todo)
            raise
        except (BrokenExecutor, OSError):
            if not stopping():
                raise
            # A pool that broke while stopping (a worker killed by the same signal): what
            # finished is on disk and indexed below; the rest resumes next time.
        if stopping():
            report.stopped_by = _STOP.signum
            report.reindexed += index_finished(store, todo)
    indexed = store.entries()
    report.finished = sum(p.run_id in indexed for p in spec.points)
    report.wall_s = time.time() - t0
    return report
