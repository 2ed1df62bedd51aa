"""Sweep throughput (runs/s): local backend with 1 and 2 workers and Ray, in one process.

Also prints the projected cost of ``--scale paper`` from measured particle-steps/s.

``python benchmarks/bench_sweep.py [--quick|--full]``

The grid is ``n_runs`` independent marginal runs of N = 216 (``L = 6``) birds; each backend
starts from an empty store, so the numbers include worker start-up (spawn, numba cache
load; ``ray.init`` for Ray), which is what a user pays. The projection divides the
particle-steps of ``configs/paper/paper.yaml`` by the particle-steps/s measured for one
large run (N = 32768, all threads), i.e. it assumes the largest runs dominate (they do:
L >= 32 is 96 % of the cost) and that C(r) sampling every 1000 steps is negligible.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def grid(store: Path, n_runs: int, steps: int) -> dict:
    return {
        "name": "bench",
        "store": str(store),
        "base": {
            "sim": {"L": 6, "control": "marginal", "lam": 0.1, "v0": 0.1, "T": 5.0e-4},
            "run": {
                "steps": steps,
                "thermalize": 0,
                "sample_every": 500,
                "corr_every": 1000,
                "checkpoint_every": steps,
            },
        },
        "grid": {"seed": list(range(n_runs))},
    }


def bench_backend(name: str, workers: int, n_runs: int, steps: int, tmp: Path) -> dict:
    from flockenv.sweep import run_sweep, sweep_from_dict

    store = tmp / f"{name}-{workers}"
    shutil.rmtree(store, ignore_errors=True)
    spec = sweep_from_dict(grid(store, n_runs, steps))
    t0 = time.perf_counter()
    rep = run_sweep(spec, backend=name, workers=workers, progress=False)
    wall = time.perf_counter() - t0
    assert rep.ok and rep.ran == n_runs, rep
    ps = sum(p.sim.N * (p.run.steps + p.run.thermalize) for p in spec.points)
    return {
        "backend": name,
        "workers": workers,
        "runs": n_runs,
        "wall_s": wall,
        "runs_per_s": n_runs / wall,
        "Mps": ps / wall / 1e6,
    }


def engine_rate(L: int, steps: int) -> float:
    """Particle-steps/s of one run at all threads (JIT warmed first)."""
    from flockenv.sim import SimConfig, Simulation

    cfg = SimConfig(L=L, control="marginal", lam=0.1, v0=0.1, T=5.0e-4)
    sim = Simulation(cfg, seed=0)
    sim.step(20)  # JIT / cache load and the first Verlet build
    t0 = time.perf_counter()
    sim.step(steps)
    return cfg.N * steps / (time.perf_counter() - t0)


def main() -> int:
    quick = "--full" not in sys.argv
    n_runs, steps = (8, 20000) if quick else (16, 50000)
    from flockenv.paper.reproduce import default_config, projected_cost
    from flockenv.sweep import load_sweep

    tmp = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    try:
        # Warm the numba cache once so the first backend does not pay compilation.
        bench_backend("local", 0, 1, 500, tmp)
        rows = [
            bench_backend("local", 1, n_runs, steps, tmp),
            bench_backend("local", 2, n_runs, steps, tmp),
        ]
        try:
            import ray  # noqa: F401

            rows.append(bench_backend("ray", 2, n_runs, steps, tmp))
        except ImportError:
            print(
                "ray not installed: skipping the ray backend (pip install 'flockenv[distributed]')"
            )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"sweep of {n_runs} runs x N=216 x {steps} steps (marginal):")
    print(f"{'backend':8s} {'workers':>7s} {'wall_s':>8s} {'runs/s':>8s} {'M p-steps/s':>12s}")
    for r in rows:
        print(
            f"{r['backend']:8s} {r['workers']:7d} {r['wall_s']:8.2f} {r['runs_per_s']:8.3f} "
            f"{r['Mps']:12.2f}"
        )
    rate = engine_rate(32, 200 if quick else 1000)
    spec = load_sweep(default_config("paper"))
    cost = projected_cost(spec)
    secs = cost["particle_steps"] / rate
    print(f"engine at N=32768 (all threads of this machine): {rate / 1e6:.2f} M particle-steps/s")
    longest = max(p.sim.N * (p.run.steps + p.run.thermalize) for p in spec.points) / rate
    print(
        f"--scale paper: {cost['runs']} runs, {cost['particle_steps']:.3g} particle-steps -> "
        f"{secs / 86400:.1f} days on this 2-core machine ({secs * 2 / 3600:.0f} core-hours); "
        f"the longest single run (N={max(p.sim.N for p in spec.points)}) alone takes "
        f"{longest / 3600:.1f} h at this rate, the floor for any cluster"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
