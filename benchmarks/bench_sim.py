"""Engine throughput: particle-steps/s vs N, threads 1 vs 2, Verlet list vs plain cell list.

Setup as in issue 2: ordered flock (marginal control, T = 0.05), lattice start,
``steps`` steps after a short JIT warm-up. Ratios are against the plain
cell-list engine (``neighbours="cells"``: a fresh cell list every step) measured
in the same run. The "noise floor" row times only the counter-based Gaussian
draws (3 per particle-step), the part no neighbour scheme can remove.

The first table times the live engine against the engine before issue #12, the
baseline: flockenv at the pinned revision :data:`baseline.BASELINE_REV`, checked out
into a temporary git worktree for the run (:mod:`baseline`). Same config, same
window code (:func:`windows.engine_rate`); the baseline runs in a worker process
(the two trees are both ``flockenv``), the windows alternate -- baseline, live,
baseline, ... -- and never overlap, and the best of ``--repeats`` is kept for each,
so the ratio holds on a loaded machine where absolute rates do not.

Run: ``python benchmarks/bench_sim.py`` (``--full`` adds N = 262144 and uses
1000 steps; ``--quick`` for a 1-minute smoke run; ``--frozen-only`` prints the
baseline table alone). It needs a git checkout holding the baseline revision.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numba
import numpy as np
from numba import njit, prange

import flockenv.sim.simulation as simmod
from flockenv.sim import SimConfig, Simulation
from flockenv.sim.rng import gaussian3

sys.path.insert(0, str(Path(__file__).resolve().parent))
import windows  # noqa: E402
from baseline import Baseline  # noqa: E402


@njit(parallel=True)  # not cached: it compiles in the noise of flockenv.sim.rng
def _noise_floor(out, key, step):
    n = out.shape[0]
    for i in prange(n):
        z0, z1, z2 = gaussian3(key, step, i, n)
        out[i, 0] = z0
        out[i, 1] = z1
        out[i, 2] = z2


def time_engine(L: int, neighbours: str, steps: int, serial_max: int | None = None) -> dict:
    cfg = SimConfig(L=L, control="marginal", T=0.05, neighbours=neighbours)
    old = simmod.SERIAL_MAX_N
    if serial_max is not None:
        simmod.SERIAL_MAX_N = serial_max
    try:
        sim = Simulation(cfg, seed=0)
        sim.step(20)  # JIT / cache load and first list build outside the timing
        r0 = sim.n_rebuilds
        t = time.perf_counter()
        sim.step(steps)
        el = time.perf_counter() - t
    finally:
        simmod.SERIAL_MAX_N = old
    return {
        "N": cfg.N,
        "rate": cfg.N * steps / el,
        "rebuilds": sim.n_rebuilds - r0,
        "seconds": el,
    }


def vs_frozen(base: Baseline, sides, steps: int, repeats: int, threads: int) -> list[dict]:
    """Live engine vs the baseline revision, windows alternating, best of ``repeats`` each.

    The table keeps its old names ("frozen"): the baseline is the same engine, now
    checked out from git instead of copied.
    """
    numba.set_num_threads(threads)
    windows_of = {
        "frozen": lambda L, n: base.call("windows:engine_rate", L, n),
        "live": windows.engine_rate,
    }
    # Outside the table: the baseline compiles its kernels into a fresh cache (the live
    # ones load from theirs), including those the first timed steps would reach.
    for run in windows_of.values():
        run(sides[0], 200)
    rows = []
    for L in sides:
        n_steps = max(steps, 2_000_000 // L**3)  # small flocks: enough steps to time
        best = {"frozen": (0.0, 0), "live": (0.0, 0)}
        for _ in range(repeats):
            for name, run in windows_of.items():
                rate, rebuilds = run(L, n_steps)
                if rate > best[name][0]:
                    best[name] = (rate, rebuilds)
        ratio = best["live"][0] / best["frozen"][0]
        rows.append(
            {
                "N": L**3,
                "threads": threads,
                "engine": "live vs frozen",
                "frozen_rate": best["frozen"][0],
                "rate": best["live"][0],
                "ratio": ratio,
                "steps": n_steps,
                "baseline": base.rev,
            }
        )
        print(
            f"| {L**3} | {threads} | {best['frozen'][0] / 1e6:.2f} | {best['live'][0] / 1e6:.2f} "
            f"| {ratio:.2f}x | {best['frozen'][1]} / {best['live'][1]} |",
            flush=True,
        )
    return rows


def time_noise(n: int, reps: int) -> float:
    out = np.empty((n, 3))
    _noise_floor(out, np.uint64(1), 0)
    t = time.perf_counter()
    for s in range(reps):
        _noise_floor(out, np.uint64(1), s)
    return n * reps / (time.perf_counter() - t)


def main(argv=None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--full", action="store_true")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--frozen-only", action="store_true", help="only the baseline table")
    p.add_argument("--repeats", type=int, default=None, help="interleaved runs per engine")
    p.add_argument("--json", type=Path, help="also write the rows as JSON here")
    a = p.parse_args(argv)
    sizes = [16, 32] if not a.full else [16, 32, 64]
    steps = 1000 if a.full else (200 if a.quick else 500)
    max_threads = numba.config.NUMBA_NUM_THREADS
    repeats = a.repeats or (2 if a.quick else 3)
    print(
        f"# engine benchmark ({platform.machine()}, {max_threads} threads max, "
        f"{steps} steps, marginal T=0.05 lattice start)\n"
    )
    frozen_sides = [8, 16, 32] + ([64] if a.full else [])
    with Baseline() as base:
        print(f"baseline: flockenv at {base.rev} (the engine before issue #12)\n")
        print("| N | threads | frozen baseline M/s | live M/s | live / frozen | rebuilds f / l |")
        print("|---|---|---|---|---|---|", flush=True)
        rows = vs_frozen(base, frozen_sides, steps, repeats, max_threads)
    if a.frozen_only:
        numba.set_num_threads(max_threads)
        if a.json:
            a.json.write_text(json.dumps(rows, indent=1))
        return rows
    print()
    print("| N | threads | engine | M particle-steps/s | vs cells (same threads) | rebuilds |")
    print("|---|---|---|---|---|---|")
    for L in sizes:
        for threads in sorted({1, max_threads}):
            numba.set_num_threads(threads)
            base = time_engine(L, "cells", steps)
            fast = time_engine(L, "verlet", steps)
            floor = time_noise(L**3, max(5, steps // 10))
            for name, r in (("cells (baseline)", base), ("verlet, co-moving", fast)):
                rows.append(
                    {
                        "N": r["N"],
                        "threads": threads,
                        "engine": name,
                        **r,
                        "ratio": r["rate"] / base["rate"],
                    }
                )
                print(
                    f"| {r['N']} | {threads} | {name} | {r['rate'] / 1e6:.2f} | "
                    f"{r['rate'] / base['rate']:.2f}x | {r['rebuilds']} |"
                )
            rows.append({"N": L**3, "threads": threads, "engine": "noise floor", "rate": floor})
            print(f"| {L**3} | {threads} | noise floor (3 Gaussians) | {floor / 1e6:.2f} | | |")
    numba.set_num_threads(max_threads)
    # Small flocks: single-threaded multi-step driver vs the per-step parallel kernel.
    print("\n| N | small-flock path | M particle-steps/s | vs per-step parallel |")
    print("|---|---|---|---|")
    for L in (3, 4, 8):
        n_steps = 20000 if L < 8 else 4000
        par = time_engine(L, "verlet", n_steps, serial_max=0)
        ser = time_engine(L, "verlet", n_steps, serial_max=10**9)
        rows.append(
            {"N": L**3, "engine": "serial driver", **ser, "ratio": ser["rate"] / par["rate"]}
        )
        print(
            f"| {L**3} | serial multi-step | {ser['rate'] / 1e6:.2f} | "
            f"{ser['rate'] / par['rate']:.1f}x |"
        )
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1))
    return rows


if __name__ == "__main__":
    main()
