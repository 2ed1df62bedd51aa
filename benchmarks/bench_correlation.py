"""Benchmark of the eq. (15)/(17) speed correlation estimators.

Times ``speed_correlation`` + ``correlation_length`` for N = 4096, 32768, 262144
(L = 16, 32, 64; density 1) on synthetic ordered flocks
(:func:`flockenv.observables.synthetic.synthetic_flock`: jittered cubic lattice,
polarization ~0.998, a scale-free and a short-range speed field), and reports
the relative error of xi against the exact O(N^2) kernel.

Methods: ``fast`` (grid/FFT + exact short pairs, the default ``auto`` above
N = 8192), ``today`` (the fast estimator before issue #12: flockenv at the pinned
revision :data:`baseline.BASELINE_REV`, checked out into a temporary git worktree and
run in a worker process, :mod:`baseline`; its bin sums are timed there, its xi fit
here, by the live ``correlation_length`` as before; timed alternating with ``fast``,
best of each, and the ``speed-up`` column is their ratio), ``exact`` (numba O(N^2);
at N = 262144 only with ``--full``, ~2.5 min per snapshot; for a large
``--snapshot`` the reference is otherwise ``exact<12``, the fast estimator with
every pair closer than 12 binned exactly, which gives the exact xi whenever
r0 < 12) and freud's
``CorrelationFunction`` where installed (``pip install freud-analysis``; N <= 32768,
r_max = L/2 - dr because freud refuses L/2; only N = 4096 with ``--quick``).

``--sweep`` instead measures the error statistics of the fast estimator quoted
in :mod:`flockenv.observables.correlation` (N = 4096: 10 seeds, N = 32768: 3
seeds; position jitter 0.1, 0.3 and 5 (~uniform); both speed fields; ~2 min).

``--snapshot FILE.npz`` (arrays ``pos``, ``vel``, ``box``; e.g. a
:class:`flockenv.sim.Simulation` run) benchmarks a saved snapshot instead.

Usage::

    .venv/bin/python benchmarks/bench_correlation.py [--quick | --full | --sweep] [--seed S]
    .venv/bin/python benchmarks/bench_correlation.py --snapshot FILE.npz [--full]
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numba
import numpy as np

from flockenv.observables.correlation import (
    correlation_length,
    speed_correlation_counts,
    speed_fluctuations,
)
from flockenv.observables.synthetic import synthetic_flock

sys.path.insert(0, str(Path(__file__).resolve().parent))
from baseline import Baseline  # noqa: E402

SIDES = (16, 32, 64)
KINDS = ("scale_free", "short_range")
DR = 0.25


def _timed(fn, repeat: int, *args) -> tuple[float, float, object]:
    """Best wall time and the CPU time of that run (seconds), and the result."""
    best = (math.inf, math.inf)
    out = None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn(*args)
        best = min(best, (time.perf_counter() - t0, time.process_time() - c0))
    return best[0], best[1], out


def _xi(edges, num, cnt) -> tuple[float, float]:
    c = np.divide(num, cnt, out=np.full(num.shape, np.nan), where=cnt > 0)
    return correlation_length(0.5 * (edges[1:] + edges[:-1]), c, cnt)


def _ours(pos, vel, box, method: str, **options) -> tuple[float, float]:
    if method == "exact<12":
        method, options = "fast", {"r_exact": 12.0}
    return _xi(*speed_correlation_counts(pos, vel, box, dr=DR, method=method, **options))


def _today(base: Baseline, pos, vel, box) -> tuple[float, float, tuple[float, float]]:
    """The baseline revision's fast estimator: (wall, CPU) seconds and (xi, r0).

    Its bin sums are timed in the worker; the xi fit (live, as when the old estimator
    was a copy in this process) is timed here and added.
    """
    wall, cpu, counts = base.call("windows:correlation_counts", pos, vel, box, DR, "fast")
    t0, c0 = time.perf_counter(), time.process_time()
    xi = _xi(*counts)
    return wall + time.perf_counter() - t0, cpu + time.process_time() - c0, xi


def _timed_interleaved(base: Baseline, methods, repeat: int, pos, vel, box) -> dict:
    """Best (wall, CPU) time and result per method, the methods run alternately."""
    best = {m: (math.inf, math.inf) for m in methods}
    out = {}
    for _ in range(repeat):
        for m in methods:
            if m == "today":
                wall, cpu, out[m] = _today(base, pos, vel, box)
            else:
                t0, c0 = time.perf_counter(), time.process_time()
                out[m] = _ours(pos, vel, box, m)
                wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            best[m] = min(best[m], (wall, cpu))
    return {m: (*best[m], out[m]) for m in methods}


def _table(
    base: Baseline, label: str, n: int, pos, vel, box, ref: str | None, freud_ok: bool, rows_out
) -> None:
    """Time the reference (``exact``, ``exact<12`` or none), today's and the live fast one."""
    rows = []
    xi_ref = math.nan
    if ref is not None:
        t, c, (xi_ref, r0) = _timed(_ours, 1, pos, vel, box, ref)
        rows.append((ref, t, c, xi_ref, r0, ""))
        if ref == "exact<12" and not r0 < 12.0:
            xi_ref = math.nan  # the reference is exact only when r0 < 12
    repeat = 3 if n <= 32768 else 5
    res = _timed_interleaved(base, ("today", "fast"), repeat, pos, vel, box)
    speedup = res["today"][0] / res["fast"][0]
    for m in ("today", "fast"):
        t, c, (xi, r0) = res[m]
        rows.append((m, t, c, xi, r0, f"{speedup:.2f}x" if m == "fast" else ""))
    if freud_ok:
        t, c, (xi, r0) = _timed(_freud, 1, pos, vel, box)
        rows.append(("freud", t, c, xi, r0, ""))
    for method, t, c, xi, r0, sp in rows:
        err = xi / xi_ref - 1.0 if math.isfinite(xi_ref) else math.nan
        err_s = "—" if math.isnan(err) or method.startswith("exact") else f"{err:+.2e}"
        print(
            f"| {n} | {label} | {method} | {t:.3f} ({c:.2f}) | {sp} | {xi:.4f} | {r0:.3f} "
            f"| {err_s} |",
            flush=True,
        )
        rows_out.append((n, label, method, t, xi, err))


def _freud(pos, vel, box) -> tuple[float, float]:
    import freud

    # freud refuses r_max = L/2; stop one bin short so its bins are ours (width DR).
    bins = int(round(0.5 * float(np.min(box)) / DR)) - 1
    r_max = bins * DR
    fbox = freud.box.Box(*box)
    cf = freud.density.CorrelationFunction(bins=bins, r_max=r_max)
    cf.compute(system=(fbox, pos - 0.5 * box), values=speed_fluctuations(vel))
    c = np.real(np.asarray(cf.correlation, dtype=complex))
    counts = np.asarray(cf.bin_counts)
    c[counts == 0] = np.nan
    # freud's bin_counts are ordered-pair counts, like ours (checked equal at N = 4096).
    return correlation_length(np.asarray(cf.bin_centers), c, counts)


def _have_freud() -> bool:
    try:
        import freud  # noqa: F401
    except ImportError:
        return False
    return True


def sweep() -> None:
    """Error statistics of ``fast`` against ``exact`` over many snapshots."""
    print("| N | snapshot | jitter | snapshots | max abs error | mean error |")
    print("|---|---|---|---|---|---|")
    for side, seeds in ((16, 10), (32, 3)):
        errs_all = []
        for kind in KINDS:
            for jitter in (0.1, 0.3, 5.0):
                errs = []
                for seed in range(seeds):
                    pos, vel, box = synthetic_flock(side, kind=kind, seed=seed, jitter=jitter)
                    xi_exact, _ = _ours(pos, vel, box, "exact")
                    if not xi_exact > 0.0:
                        continue  # C(first bin) <= 0: xi = 0, no relative error
                    errs.append(_ours(pos, vel, box, "fast")[0] / xi_exact - 1.0)
                errs_all += errs
                print(
                    f"| {side**3} | {kind} | {jitter} | {len(errs)} | "
                    f"{np.max(np.abs(errs)):.1e} | {np.mean(errs):+.1e} |",
                    flush=True,
                )
        e = np.asarray(errs_all)
        rms = np.sqrt(np.mean(e * e))
        print(f"| {side**3} | all | | {e.size} | {np.max(np.abs(e)):.1e} | rms {rms:.1e} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_true", help="under a minute: freud at N=4096 only")
    mode.add_argument("--full", action="store_true", help="also exact at N=262144 (~5 min)")
    mode.add_argument("--sweep", action="store_true", help="error statistics only (~2 min)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--snapshot", type=Path, help="benchmark this .npz (pos, vel, box)")
    args = ap.parse_args()
    if args.sweep:
        sweep()
        return

    have_freud = _have_freud()
    if have_freud:
        import freud

        freud.parallel.set_num_threads(numba.get_num_threads())
    with Baseline() as base:
        _timings(args, have_freud, base)


def _timings(args: argparse.Namespace, have_freud: bool, base: Baseline) -> None:
    # Compile (or load the numba cache) outside the timings; the baseline compiles
    # into a fresh cache of its own.
    p, v, b = synthetic_flock(6, seed=0)
    for m in ("exact", "fast"):
        _ours(p, v, b, m)
    _today(base, p, v, b)

    print(
        f"threads: numba {numba.get_num_threads()}, cpus {os.cpu_count()}; dr = {DR}; "
        f"seed {args.seed}; seconds = best wall time (CPU time of that run); "
        f"today = flockenv at {base.rev}\n"
    )
    print("| N | snapshot | method | seconds | speed-up vs today | xi | r0 | rel. error of xi |")
    print("|---|---|---|---|---|---|---|---|")
    rows: list = []
    if args.snapshot is not None:
        d = np.load(args.snapshot)
        pos, vel, box = d["pos"], d["vel"], np.asarray(d["box"], dtype=float)
        ref = "exact" if len(pos) <= 32768 or args.full else "exact<12"
        _table(base, args.snapshot.name, len(pos), pos, vel, box, ref, False, rows)
        return
    for side in SIDES:
        n = side**3
        for kind in KINDS:
            pos, vel, box = synthetic_flock(side, kind=kind, seed=args.seed)
            freud_ok = have_freud and (n <= 4096 or (n <= 32768 and not args.quick))
            ref = "exact" if n <= 32768 or args.full else None
            _table(base, kind, n, pos, vel, box, ref, freud_ok, rows)
    if not have_freud:
        print("\nfreud not installed (pip install freud-analysis): its rows are skipped.")


if __name__ == "__main__":
    main()
