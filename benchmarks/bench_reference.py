"""The engine against an independent minimal Verlet-list code, in one process.

    python benchmarks/bench_reference.py [--quick] [--threads 2] [--repeats 5]

Both codes step the same flock from the same state: the engine's state after
``--settle`` steps from the lattice (1000 by default: the neighbour count has grown as
in real runs), at N = 32 768 (L = 32, marginal law, T = 0.05, the SimConfig defaults
otherwise) and in flock_v1's long box 64 x 4 x 4 (N = 1024, its physics: v0 = 0.1,
T = 5e-4, marginal lam = 0.01). The reference is ``benchmarks/reference_verlet.py``
(plain Verlet list with a skin, one pair loop, ``prange`` over birds). Windows of
``--steps`` steps alternate between the two codes, ``--repeats`` each; the table gives
the best window of each in particle-steps per second and their ratio (issue "the engine
at four times an independent reference" asks for >= 4x at 2 threads).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numba

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from reference_verlet import ReferenceFlock  # noqa: E402

from flockenv.sim import SimConfig, Simulation  # noqa: E402

CASES = {
    "cube N=32768": dict(L=32, control="marginal", T=0.05),
    "64x4x4 (flock_v1)": dict(L=64, box=(64, 4, 4), control="marginal", lam=0.01, v0=0.1, T=5e-4),
}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--steps", type=int, default=200, help="steps per timing window")
    p.add_argument("--repeats", type=int, default=5, help="windows per code")
    p.add_argument("--settle", type=int, default=1000, help="engine steps before timing")
    p.add_argument("--full", action="store_true", help="as the default (run_all.py passes it)")
    p.add_argument("--quick", action="store_true", help="smaller flock, short windows")
    a = p.parse_args(argv)
    numba.set_num_threads(a.threads)
    cases = dict(CASES)
    if a.quick:
        cases = {
            "cube N=4096": dict(L=16, control="marginal", T=0.05),
            **dict(list(CASES.items())[1:]),
        }
        a.steps, a.repeats, a.settle = 50, 3, 200
    print(f"{a.threads} threads, windows of {a.steps} steps, best of {a.repeats}")
    print("| flock | engine M/s | reference M/s | engine / reference |")
    print("|---|---|---|---|")
    for name, kw in cases.items():
        cfg = SimConfig(**kw)
        sim = Simulation(cfg, seed=0)
        sim.step(a.settle)
        box = cfg.box if cfg.box is not None else (cfg.L,) * 3
        flock = ReferenceFlock(
            sim.pos, sim.vel, box, J=cfg.J, r_c=cfg.r_c, v0=cfg.v0, lam=cfg.lam, T=cfg.T,
            dt=cfg.dt, skin=cfg.skin,
        )  # fmt: skip
        flock.run(2)  # compile outside the timing
        n = sim.pos.shape[0]
        best = {"engine": 0.0, "reference": 0.0}
        for _ in range(a.repeats):
            for code, run in (("engine", sim.step), ("reference", flock.run)):
                t0 = time.perf_counter()
                run(a.steps)
                rate = n * a.steps / (time.perf_counter() - t0)
                best[code] = max(best[code], rate)
        e, r = best["engine"], best["reference"]
        print(f"| {name} | {e / 1e6:.2f} | {r / 1e6:.2f} | {e / r:.2f}x |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
