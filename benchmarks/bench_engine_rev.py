"""The engine against itself at an earlier revision, as the learners step it.

    python benchmarks/bench_engine_rev.py [--quick] [--threads 1] [--rev REV]

A worker of an evaluation or a search runs one numba thread and steps its flock in
calls of ``substeps`` physics steps (flock_v1: 10 a decision). This benchmark times
exactly that -- ``Simulation.step(10)`` over and over, one thread by default -- for the
live engine and for flockenv at ``--rev`` (default :data:`ENGINE_BEFORE`: main before
the issue "the engine at four times an independent reference" changed the engine),
checked out by :class:`baseline.Baseline` and run in its own process. Both step the
same flock (same config, seed, settle steps, so the same trajectory: the live engine is
bitwise the earlier one); windows alternate, and the best of ``--repeats`` is kept for
each, so the ratio holds on a loaded machine where absolute rates do not. Two processes
can differ in speed by more than the change measured (their memory layouts differ;
repeated runs of this table scatter by ~20 %), so a second table times the one change
in one process, on one flock: ``step()`` through the driver against the per-step path
(:func:`driver_ab`), in calls of 10 and of 200 steps, for the flocks the change
reaches (above ``SERIAL_MAX_N`` birds).

Cases: flock_v1's long box 64 x 4 x 4 (N = 1024, v0 = 0.1, T = 5e-4, marginal
lam = 0.01) and its small box 3^3 (N = 27), both after 1000 settle steps; the
N = 32 768 cube (marginal, T = 0.05) after 1000 steps.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numba

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

import windows  # noqa: E402
from baseline import Baseline  # noqa: E402

#: main before the engine work of the issue (the step driver for every flock): the baseline.
ENGINE_BEFORE = "d94e07d3baa5be45f4bef3bc2fcf28fbec564382"

V1 = dict(control="marginal", lam=0.01, v0=0.1, T=5e-4)
#: name -> (SimConfig keywords, calls per window).
CASES = {
    "64x4x4 (flock_v1)": (dict(L=64, box=(64, 4, 4), **V1), 40),
    "3^3 (flock_v1)": (dict(L=3, **V1), 400),
    "cube N=32768": (dict(L=32, control="marginal", T=0.05), 3),
}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--rev", default=ENGINE_BEFORE, help="the baseline revision")
    p.add_argument("--per-call", type=int, default=10, help="steps per step() call")
    p.add_argument("--repeats", type=int, default=7, help="windows per code")
    p.add_argument("--settle", type=int, default=1000, help="steps before timing")
    p.add_argument("--full", action="store_true", help="as the default (run_all.py passes it)")
    p.add_argument("--quick", action="store_true", help="no cube, short windows")
    a = p.parse_args(argv)
    numba.set_num_threads(a.threads)
    cases = dict(CASES)
    scale = 1
    if a.quick:
        cases.pop("cube N=32768")
        a.repeats, a.settle, scale = 3, 200, 4
    print(f"{a.threads} thread(s), step({a.per_call}) calls, best of {a.repeats} windows")
    print(f"baseline: flockenv at {a.rev[:12]}")
    print("| flock | live M/s | baseline M/s | live / baseline |")
    print("|---|---|---|---|")
    with Baseline(a.rev) as base:
        for name, (kw, calls) in cases.items():
            calls = max(1, calls // scale)
            windows.flock_setup(name, kw, a.settle)
            base.call("windows:flock_setup", name, kw, a.settle)
            best = {"live": 0.0, "base": 0.0}
            for _ in range(a.repeats):
                best["base"] = max(
                    best["base"], base.call("windows:flock_rate", name, calls, a.per_call)
                )
                best["live"] = max(best["live"], windows.flock_rate(name, calls, a.per_call))
            e, b = best["live"], best["base"]
            print(f"| {name} | {e / 1e6:.2f} | {b / 1e6:.2f} | {e / b:.2f}x |")
    print()
    print(f"in one process, one flock: the driver against the per-step path, {a.threads} thread(s)")
    print("| flock | steps per call | per-step M/s | driver M/s | driver / per-step |")
    print("|---|---|---|---|---|")
    for name, (kw, calls) in cases.items():
        if name.startswith("3^3"):
            continue  # N = 27 ran through the driver before too
        for per_call in sorted({a.per_call, 200}):
            n_calls = max(1, calls * a.per_call // per_call // scale)
            per, drv = driver_ab(kw, a.settle, n_calls, per_call, a.repeats)
            print(f"| {name} | {per_call} | {per / 1e6:.2f} | {drv / 1e6:.2f} | {drv / per:.2f}x |")
    return 0


def driver_ab(kw: dict, settle: int, calls: int, per_call: int, repeats: int) -> tuple:
    """Best particle-steps/s of the per-step path and of the driver, on one flock.

    The same :class:`~flockenv.sim.Simulation` alternates between the two: the per-step
    path is forced by raising ``SERIAL_MIN_STEPS`` above ``per_call`` (what every flock
    above ``SERIAL_MAX_N`` birds ran before the driver took their step batches). One
    flock, so one memory layout: the ratio is free of what differs between processes.
    """
    from flockenv.sim import SimConfig, Simulation
    from flockenv.sim import simulation as simmod

    sim = Simulation(SimConfig(**kw), seed=0)
    sim.step(settle)
    old = simmod.SERIAL_MIN_STEPS
    best = {"per": 0.0, "drv": 0.0}
    try:
        for _ in range(repeats):
            for mode in ("per", "drv"):
                simmod.SERIAL_MIN_STEPS = old if mode == "drv" else per_call + 1
                t = time.perf_counter()
                for _ in range(calls):
                    sim.step(per_call)
                rate = sim.N * calls * per_call / (time.perf_counter() - t)
                best[mode] = max(best[mode], rate)
    finally:
        simmod.SERIAL_MIN_STEPS = old
    return best["per"], best["drv"]


if __name__ == "__main__":
    raise SystemExit(main())
