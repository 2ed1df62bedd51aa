"""Batched flocks: baseline and batched paths timed in the same run, with their ratios.

Three measurements, each variant timed ``reps`` times interleaved with the others
and summarised by the **median** (the machine may be shared: the median of
interleaved repetitions is robust to a busy moment without keeping only the
luckiest one). The engine's and the collectors' results are checked bitwise
against their baselines:

1. **Engine**, ``B = 64`` flocks of ``N = 27`` and ``N = 64`` (L = 3, 4; marginal
   control, T = 0.05, lattice start), aggregate particle-steps/s:
   ``loop step(1)`` (the baseline: one ``Simulation`` per flock, ``sim.step(1)`` for
   each in turn), ``frozen loop step(1)`` (the same loop over the engine before the
   batch and engine work: flockenv at the pinned revision
   :data:`baseline.BASELINE_REV`, checked out into a temporary git worktree and run
   in a worker process, :mod:`baseline`; its windows take their turn among the
   others and time themselves there),
   ``batch step(1)`` (one ``BatchSimulation.step(1)`` call for all
   flocks), and, for reference, ``batch step(10)`` and ``loop step(10)``
   (sample-and-hold substeps).
2. **Collection**, ``FlockVecEnv`` over 64 default flock envs of ``N = 27``
   (default features, ``xi`` every 50 steps), agent-steps/s of ``venv.step``:
   ``batched=False`` (the baseline: one ``Simulation.step`` and one ``step_array``
   per flock), ``batched=True, vectorised=False`` (one batched physics call, then
   each env's ``step_array`` on its view) and ``vectorised=True`` (batched physics
   and the vectorised post-physics step, :class:`flockenv.env.batch.LockstepBookkeeping`).
3. **Env per-call overhead** at ``N = 64``: the time of one env step over the raw
   physics step of the same flock, ``Simulation.step(1)``: for one env's
   ``step_array`` (its own ``Simulation``), and per flock for the vectorised
   collector of 64 such flocks (its step time / 64) -- over the per-flock raw step
   and over the per-flock share of the ``BatchSimulation`` step it contains.

Each part runs with 1 numba thread and with all of them (``numba.set_num_threads``).

Run: ``python benchmarks/bench_batch.py`` (``--quick`` for a smoke run, ``--full``
for longer timings, ``--json out.json`` to save the numbers). It needs a git checkout
holding the baseline revision.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numba
import numpy as np

from flockenv.env.flock import FlockParallelEnv
from flockenv.sim import BatchSimulation, SimConfig, Simulation
from flockenv.wrappers import FlockVecEnv

sys.path.insert(0, str(Path(__file__).resolve().parent))
from baseline import BASELINE_REV, Baseline  # noqa: E402

B = 64
SIZES = (3, 4)


def _median_times(variants: dict[str, Callable[[], float | None]], reps: int) -> dict[str, float]:
    """Median wall time of each variant over ``reps`` interleaved repetitions.

    A variant that returns a number has timed itself (a window of the baseline
    worker: its time there, without the call's round trip); otherwise its wall time
    here counts.
    """
    times: dict[str, list[float]] = {k: [] for k in variants}
    for _ in range(reps):
        for name, fn in variants.items():
            t = time.perf_counter()
            own = fn()
            times[name].append(time.perf_counter() - t if own is None else own)
    return {k: float(np.median(v)) for k, v in times.items()}


def measure_engine(base: Baseline, L: int, steps: int, reps: int) -> dict:
    """Aggregate particle-steps/s of ``B`` flocks: per-flock loop vs one batch call."""
    cfgs = [SimConfig(L=L, control="marginal", T=0.05) for _ in range(B)]
    sims = [Simulation(c, seed=b) for b, c in enumerate(cfgs)]
    base.call("windows:loop_setup", L, B)  # the same flocks and warm-up, in the worker
    batch = BatchSimulation(cfgs, seeds=range(B))
    for s in sims:  # JIT / cache load and the first list builds outside the timing
        s.step(10).step(1)
    batch.step(10).step(1)

    def loop1() -> None:
        for _ in range(steps):
            for s in sims:
                s.step(1)

    def frozen1() -> float:
        return base.call("windows:loop_step1", steps)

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
        "frozen loop step(1)": frozen1,
        "loop step(1)": loop1,
        "batch step(1)": batch1,
        "batch step(10)": batch10,
        "loop step(10)": loop10,
    }
    med = _median_times(variants, reps)
    # Same seeds, same number of steps each variant: the states must agree bitwise.
    for b in (0, B - 1):
        assert np.array_equal(batch.vel(b), sims[b].vel), "batch and loop diverged"
    n = cfgs[0].N
    steps_done = {k: steps if "(1)" in k else 10 * (steps // 10) for k in variants}
    rates = {k: B * n * steps_done[k] / med[k] for k in variants}
    return {"N": n, "B": B, "steps": steps, "reps": reps, "rates": rates}


COLLECTORS = {
    "batched=False": {"batched": False},
    "batched, per-env step": {"batched": True, "vectorised": False},
    "vectorised": {"batched": True, "vectorised": True},
}


def measure_collection(L: int, steps: int, reps: int) -> dict:
    """Agent-steps/s of ``FlockVecEnv.step`` over ``B`` flocks, for each collector."""
    cfgs = [{"L": L, "max_cycles": 10**6}] * B
    venvs = {name: FlockVecEnv(cfgs, seed=0, **kw) for name, kw in COLLECTORS.items()}
    rng = np.random.default_rng(0)
    n = venvs["vectorised"].num_envs
    actions = [rng.normal(0.0, 0.05, (n, 1)).astype(np.float32) for _ in range(steps)]
    last: dict[str, tuple] = {}
    for venv in venvs.values():
        venv.reset()
        for a in actions[:10]:  # JIT / cache load outside the timing
            venv.step(a)

    def run(name: str) -> Callable[[], None]:
        venv = venvs[name]

        def go() -> None:
            for a in actions:
                last[name] = venv.step(a)

        return go

    med = _median_times({name: run(name) for name in venvs}, reps)
    ref = last["batched=False"]
    for name in venvs:  # every collector took the same steps: bitwise the same outputs
        out = last[name]
        assert np.array_equal(ref[0], out[0]) and np.array_equal(ref[1], out[1]), name
    return {
        "N": L**3,
        "B": B,
        "steps": steps,
        "reps": reps,
        "seconds_per_step": {k: v / steps for k, v in med.items()},
        "rates": {k: n * steps / v for k, v in med.items()},
    }


def measure_overhead(steps: int, reps: int) -> dict:
    """Env step time over the raw ``Simulation.step(1)`` time, at ``N = 64``."""
    env = FlockParallelEnv(L=4, max_cycles=10**6)
    env.reset_array(seed=0)
    sim = Simulation(env.config.sim_config(), seed=1)  # the env's physics, no env
    sim.set_speed_force(np.full(64, 0.01))
    venv = FlockVecEnv([{"L": 4, "max_cycles": 10**6}] * B, seed=0, vectorised=True)
    venv.reset()
    batch = venv.physics.batch
    act = np.full(64, 0.01)
    vact = np.full((venv.num_envs, 1), 0.01)
    for _ in range(10):
        env.step_array(act)
        sim.step(1)
        venv.step(vact)

    def raw() -> None:
        for _ in range(steps):
            sim.step(1)

    def env_step() -> None:
        for _ in range(steps):
            env.step_array(act)

    def vec_step() -> None:
        for _ in range(steps):
            venv.step(vact)

    def batch_step() -> None:  # the physics the vector step contains (held forces)
        for _ in range(steps):
            batch.step(1)

    med = _median_times(
        {
            "Simulation.step(1)": raw,
            "env.step_array": env_step,
            "vectorised / 64": vec_step,
            "BatchSimulation.step(1) / 64": batch_step,
        },  # fmt: skip
        reps,
    )
    per_call = {k: v / steps for k, v in med.items()}
    per_call["vectorised / 64"] /= B
    per_call["BatchSimulation.step(1) / 64"] /= B
    return {"N": 64, "steps": steps, "reps": reps, "seconds": per_call}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short smoke run")
    parser.add_argument("--full", action="store_true", help="longer timings")
    parser.add_argument("--json", help="write the numbers to this file")
    args = parser.parse_args(argv)
    steps, reps = (20, 3) if args.quick else (200, 7) if args.full else (40, 5)
    max_threads = numba.config.NUMBA_NUM_THREADS
    thread_counts = sorted({1, max_threads})
    print(
        f"# batched flocks ({platform.machine()}, up to {max_threads} numba threads, "
        f"B = {B} flocks, median of {reps} interleaved repetitions)\n"
    )
    out: dict[str, list] = {"engine": [], "collection": [], "overhead": []}

    print("## 1. Engine: aggregate particle-steps/s (marginal, T = 0.05)\n")
    print(f"frozen loop: flockenv at {BASELINE_REV} (the engine before issue #12)\n")
    print(
        "| N | threads | frozen loop step(1) | loop step(1) | batch step(1) | batch step(10) "
        "| loop step(10) | batch step(1) / loop step(1) | batch step(1) / frozen loop |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    # The baseline worker lives for part 1 only; it takes this process's thread count
    # at each call (Baseline.call), so both sides run on the same threads.
    with Baseline() as baseline:
        for threads in thread_counts:
            numba.set_num_threads(threads)
            for L in SIZES:
                r = measure_engine(baseline, L, steps, reps)
                r["threads"] = threads
                r["baseline"] = baseline.rev
                out["engine"].append(r)
                q = r["rates"]
                base = q["loop step(1)"]
                fz = q["frozen loop step(1)"]
                print(
                    f"| {r['N']} | {threads} | {fz / 1e6:.2f} M | {base / 1e6:.2f} M | "
                    f"{q['batch step(1)'] / 1e6:.2f} M | {q['batch step(10)'] / 1e6:.2f} M | "
                    f"{q['loop step(10)'] / 1e6:.2f} M | **{q['batch step(1)'] / base:.2f}x** | "
                    f"**{q['batch step(1)'] / fz:.2f}x** |",
                    flush=True,
                )

    print(f"\n## 2. FlockVecEnv collection, {B} flocks of N = 27: agent-steps/s\n")
    names = list(COLLECTORS)
    print(
        "| threads | "
        + " | ".join(names)
        + " | batched per-env / batched=False | vectorised / batched=False |"
    )
    print("|---:|" + "---:|" * (len(names) + 2))
    for threads in thread_counts:
        numba.set_num_threads(threads)
        col = measure_collection(3, steps, reps)
        col["threads"] = threads
        out["collection"].append(col)
        q = col["rates"]
        base = q["batched=False"]
        cells = " | ".join(f"{q[k] / 1e6:.3f} M" for k in names)
        print(
            f"| {threads} | {cells} | {q['batched, per-env step'] / base:.2f}x | "
            f"**{q['vectorised'] / base:.2f}x** |",
            flush=True,
        )

    print("\n## 3. Env per-call overhead at N = 64 (time per flock step, us)\n")
    print(
        "| threads | Simulation.step(1) | env.step_array | vectorised / 64 "
        "| BatchSimulation.step(1) / 64 | step_array / raw | vectorised / raw "
        "| vectorised / batch physics |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    for threads in thread_counts:
        numba.set_num_threads(threads)
        ov = measure_overhead(steps, reps)
        ov["threads"] = threads
        out["overhead"].append(ov)
        t = ov["seconds"]
        raw, env_t = t["Simulation.step(1)"], t["env.step_array"]
        vec, phys = t["vectorised / 64"], t["BatchSimulation.step(1) / 64"]
        print(
            f"| {threads} | {raw * 1e6:.1f} | {env_t * 1e6:.1f} | {vec * 1e6:.1f} | "
            f"{phys * 1e6:.1f} | {env_t / raw:.2f}x | **{vec / raw:.2f}x** | {vec / phys:.2f}x |",
            flush=True,
        )
    numba.set_num_threads(max_threads)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
