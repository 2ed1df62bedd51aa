"""Batched engine: particle-steps/s of B = 64 flocks, BatchSimulation vs a Simulation loop.

For N = 27 and N = 64 (L = 3, 4; marginal control, T = 0.05, lattice start), all
in the same run:

* ``loop step(1)`` (the baseline of the ratios): today's collector path, one
  ``Simulation`` per flock and ``sim.step(1)`` for each flock in turn;
* ``batch step(1)``: one ``BatchSimulation.step(1)`` call advancing all flocks;
* ``batch step(10)``: one call of 10 steps (sample-and-hold substeps);
* ``loop step(10)``: the per-flock loop with 10-step calls (each flock then uses
  the single-threaded multi-step driver), for reference.

Then RL collection: ``FlockVecEnv`` over 64 default flock envs of N = 27 (default
features, ``xi`` every 50 steps), agent-steps/s of ``venv.step`` with
``batched=True`` (one BatchSimulation call per vector step, each env's own
``step_array`` on a view of its flock) vs ``batched=False`` (today's path: one
``Simulation.step`` per flock); the outputs are checked bitwise equal.

The machine may be shared: each variant is timed ``reps`` times, interleaved with
the others, and the best repetition is kept, so the ratios compare quiet moments
of every variant. The batch results are checked bitwise against the loop's.

Run: ``python benchmarks/bench_batch.py`` (``--quick`` for a smoke run, ``--full``
for longer timings, ``--json out.json`` to save the numbers).
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numba
import numpy as np

from flockenv.sim import BatchSimulation, SimConfig, Simulation
from flockenv.wrappers import FlockVecEnv

B = 64
SIZES = (3, 4)


def _configs(L: int) -> list[SimConfig]:
    return [SimConfig(L=L, control="marginal", T=0.05) for _ in range(B)]


def measure(L: int, steps: int, reps: int) -> dict:
    cfgs = _configs(L)
    sims = [Simulation(c, seed=b) for b, c in enumerate(cfgs)]
    batch = BatchSimulation(cfgs, seeds=range(B))
    for s in sims:  # JIT / cache load and the first list builds outside the timing
        s.step(10).step(1)
    batch.step(10).step(1)

    def loop1() -> None:
        for _ in range(steps):
            for s in sims:
                s.step(1)

    def loop10() -> None:
        for _ in range(steps // 10):
            for s in sims:
                s.step(10)

    def batch1() -> None:
        for _ in range(steps):
            batch.step(1)

    def batch10() -> None:
        for _ in range(steps // 10):
            batch.step(10)

    variants = {
        "loop step(1)": loop1,
        "batch step(1)": batch1,
        "batch step(10)": batch10,
        "loop step(10)": loop10,
    }
    best = dict.fromkeys(variants, np.inf)
    for _ in range(reps):
        for name, fn in variants.items():
            t = time.perf_counter()
            fn()
            best[name] = min(best[name], time.perf_counter() - t)
    # Same seeds, same number of steps each variant: the states must agree bitwise.
    for b in (0, B - 1):
        assert np.array_equal(batch.vel(b), sims[b].vel), "batch and loop diverged"
    n = cfgs[0].N
    steps_done = {k: steps if "(1)" in k else 10 * (steps // 10) for k in variants}
    rates = {k: B * n * steps_done[k] / best[k] for k in variants}
    return {"N": n, "B": B, "steps": steps, "reps": reps, "rates": rates}


def measure_collection(steps: int, reps: int) -> dict:
    cfgs = [{"L": 3, "max_cycles": 10**6}] * B
    venvs = {
        name: FlockVecEnv(cfgs, seed=0, batched=name == "batched")
        for name in ("per-env", "batched")
    }
    rng = np.random.default_rng(0)
    n = venvs["batched"].num_envs
    actions = [rng.normal(0.0, 0.05, (n, 1)).astype(np.float32) for _ in range(steps)]
    last = {}
    for venv in venvs.values():
        venv.reset()
        for a in actions[:10]:  # JIT / cache load outside the timing
            venv.step(a)
    best = dict.fromkeys(venvs, np.inf)
    for _ in range(reps):
        for name, venv in venvs.items():
            t = time.perf_counter()
            for a in actions:
                last[name] = venv.step(a)
            best[name] = min(best[name], time.perf_counter() - t)
    a, b = last["per-env"], last["batched"]
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]), "collection diverged"
    return {
        "N": 27,
        "B": B,
        "steps": steps,
        "reps": reps,
        "rates": {k: n * steps / v for k, v in best.items()},
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short smoke run")
    parser.add_argument("--full", action="store_true", help="longer timings")
    parser.add_argument("--json", help="write the numbers to this file")
    args = parser.parse_args(argv)
    steps, reps = (20, 2) if args.quick else (200, 7) if args.full else (40, 5)
    print(
        f"# batched engine ({platform.machine()}, up to {numba.config.NUMBA_NUM_THREADS} numba "
        f"threads, B = {B} flocks, marginal T=0.05, best of {reps} interleaved repetitions)\n"
    )
    print(
        "| N | threads | loop step(1) | batch step(1) | batch step(10) | loop step(10) "
        "| batch step(1) / loop | batch step(10) / loop |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    rows = []
    max_threads = numba.config.NUMBA_NUM_THREADS
    for threads in sorted({1, max_threads}):
        numba.set_num_threads(threads)
        for L in SIZES:
            r = measure(L, steps, reps)
            r["threads"] = threads
            rows.append(r)
            q = r["rates"]
            base = q["loop step(1)"]
            print(
                f"| {r['N']} | {threads} | {base / 1e6:.2f} M | {q['batch step(1)'] / 1e6:.2f} M | "
                f"{q['batch step(10)'] / 1e6:.2f} M | {q['loop step(10)'] / 1e6:.2f} M | "
                f"{q['batch step(1)'] / base:.2f}x | {q['batch step(10)'] / base:.2f}x |",
                flush=True,
            )
    numba.set_num_threads(max_threads)
    print("(aggregate particle-steps/s over all flocks; ratios > 1: the batch is faster)")
    print(f"\nFlockVecEnv collection, {B} flocks of N = 27 (agent-steps/s):\n")
    print("| threads | batched=False | batched=True | ratio |")
    print("|---:|---:|---:|---:|")
    for threads in sorted({1, max_threads}):
        numba.set_num_threads(threads)
        col = measure_collection(steps, reps)
        col["threads"] = threads
        q = col["rates"]
        print(
            f"| {threads} | {q['per-env'] / 1e6:.3f} M | {q['batched'] / 1e6:.3f} M | "
            f"{q['batched'] / q['per-env']:.2f}x |",
            flush=True,
        )
        rows.append({"collection": col})
    numba.set_num_threads(max_threads)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
