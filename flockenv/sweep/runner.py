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
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
import time
import traceback
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from flockenv.parallel import JobPool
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
    """

    total: int = 0
    skipped: int = 0
    ran: int = 0
    reindexed: int = 0
    failed: dict[str, str] | None = None
    wall_s: float = 0.0

    @property
    def ok(self) -> bool:
        """No run failed."""
        return not self.failed


def _set_threads(threads: int) -> None:
    if "numba" in sys.modules:
        # Already imported (in-process run, or a reused worker): numba refuses a
        # changed NUMBA_NUM_THREADS once its threads exist, so only set the count.
        import numba

        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    else:
        os.environ["NUMBA_NUM_THREADS"] = str(threads)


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
    """
    _set_threads(threads)
    from flockenv.config import dataclass_from_dict
    from flockenv.sim import SimConfig
    from flockenv.simulate import (
        RunConfig,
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
            with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
                path = simulate(sim_cfg, run_cfg, progress=False)
            if buf.getvalue():
                log.write(buf.getvalue())
            summary = summarize(load_result(path))
            wall = time.time() - started
            say(f"done in {wall:.1f} s: " + " ".join(f"{k}={v:.5g}" for k, v in summary.items()))
            return {"ok": True, "meta": read_meta(path), "summary": summary, "wall_s": wall}
        except BaseException as exc:  # noqa: BLE001 - report every failure to the driver
            say("FAILED\n" + traceback.format_exc())
            if isinstance(exc, KeyboardInterrupt | SystemExit):
                raise
            return {"ok": False, "error": f"{type(exc).__name__}: {exc}"}


def _args(point: RunPoint, store: Store, threads: int) -> tuple[Any, ...]:
    return (point.sim.to_dict(), asdict(point.run), str(store.log_path(point.run_id)), threads)


class _Backend:
    """Submit tasks, yield ``(point, result)`` as they complete."""

    def run(
        self, points: list[RunPoint], store: Store, threads: int
    ) -> Iterable[tuple[RunPoint, dict[str, Any]]]:  # pragma: no cover - interface
        raise NotImplementedError


def _run_point_args(args: tuple[Any, ...]) -> dict[str, Any]:
    return run_point_task(*args)


class LocalBackend(_Backend):
    """A :class:`~flockenv.parallel.JobPool` of ``workers`` processes (``workers=0``: in-process).

    Spawned workers (see :mod:`flockenv.parallel`) use ``threads`` numba threads and die
    with the driver, so a killed sweep leaves no orphan writing checkpoints. At most
    ``2 * workers`` tasks are in flight so a kill loses no queued work; a crashed worker
    fails its run (and the runs still in flight) instead of the sweep.
    """

    def __init__(self, workers: int = 1) -> None:
        self.workers = max(0, int(workers))

    def run(self, points, store, threads):  # noqa: D102
        points = list(points)
        pool = JobPool(max(1, self.workers), threads, in_process=self.workers == 0)
        with pool:
            tasks = (_args(p, store, threads) for p in points)
            for i, res in pool.imap(_run_point_args, tasks, return_exceptions=True):
                if isinstance(res, BaseException):  # a crashed worker process
                    res = {"ok": False, "error": f"{type(res).__name__}: {res}"}
                yield points[i], res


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

    def run(self, points, store, threads):  # noqa: D102
        try:
            import ray
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise RuntimeError(
                "the ray backend needs Ray: pip install 'flockenv[distributed]' (ray>=2.9)"
            ) from exc
        started_here = not ray.is_initialized()
        if started_here:
            kwargs: dict[str, Any] = {"ignore_reinit_error": True, "log_to_driver": False}
            if self.address:
                kwargs["address"] = self.address
            elif self.num_cpus:
                kwargs["num_cpus"] = self.num_cpus
            # Workers inherit the thread count through the runtime environment.
            kwargs["runtime_env"] = {"env_vars": {"NUMBA_NUM_THREADS": str(threads)}}
            ray.init(**kwargs)
        try:
            task = ray.remote(num_cpus=threads, max_retries=2)(run_point_task)
            refs = {task.remote(*_args(p, store, threads)): p for p in points}
            pending = list(refs)
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    try:
                        res = ray.get(ref)
                    except Exception as exc:  # noqa: BLE001 - a lost worker or node
                        res = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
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


def run_sweep(
    spec: SweepSpec,
    *,
    backend: str | _Backend = "local",
    workers: int = 1,
    address: str | None = None,
    threads_per_worker: int = 1,
    progress: bool = True,
    on_result: Callable[[RunPoint, dict[str, Any]], None] | None = None,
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

    Returns:
        A :class:`SweepReport`.
    """
    t0 = time.time()
    store = Store(spec.store)
    store.root.mkdir(parents=True, exist_ok=True)
    indexed = store.entries()
    report = SweepReport(total=len(spec.points), failed={})
    todo: list[RunPoint] = []
    for p in spec.points:
        if p.run_id in indexed:
            report.skipped += 1
        elif store.is_finished(p.run_id, run_identity(p.sim, p.run)):
            # Finished before a kill, never indexed: index it without recomputing.
            from flockenv.simulate import load_result, read_meta, summarize

            path = store.result_path(p.run_id)
            meta = read_meta(path)
            entry = make_entry(
                p.run_id,
                meta,
                params=p.params,
                path=path,
                root=store.root,
                summary=summarize(load_result(path)),
                wall_s=meta.get("wall_seconds_last_segment"),
            )
            store.append(entry)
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
        disable=not progress,
        unit="run",
        desc=spec.name,
        dynamic_ncols=True,
    )
    with bar:
        for p, res in be.run(todo, store, threads_per_worker):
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
            else:
                report.failed[p.run_id] = res.get("error", "unknown error")
                bar.write(
                    f"run {p.run_id} failed: {report.failed[p.run_id]} "
                    f"(log: {store.log_path(p.run_id)})"
                )
            bar.update(1)
            if on_result is not None:
                on_result(p, res)
    report.wall_s = time.time() - t0
    return report
