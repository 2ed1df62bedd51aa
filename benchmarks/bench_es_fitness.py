"""What one ES fitness evaluation costs, against the engine's raw time for its physics.

    python benchmarks/bench_es_fitness.py [--quick] [--candidates 8] [--seeds 4] [--rev REV]

One process, one numba thread (a worker's setting). The ES scores every candidate of a
generation on the same seeds by the task's evaluation (``configs/eval/flock_v2.yaml``:
the reference's warm start, a 200-unit burn-in under the candidate, the measured
episode; :mod:`agents.es.fitness`). Three timings, the warm starts computed first and
not counted:

* ``3^3 per job``: a few (candidate, seed) runs one by one
  (:func:`baselines.evaluate.run.run_policy`), as the ES ran them before lock-step batches;
* ``3^3 lock step``: all ``candidates x seeds`` runs of 3^3 as one batch
  (:func:`baselines.evaluate.run.run_policy_batch`, what the ES runs now), per run;
* ``64x4x4 per job``: one run of the long box (one per worker);
* ``... scored burn-in``: the lock step and the long box again with the burn-in scored
  (``burn_in_xi=True``: ``xi`` and rewards computed during it, as before the burn-in ran
  state-only; the records are the same bitwise), so the difference is what leaving ``xi``
  out of the burn-in saves;

``--rev REV`` instead compares the live code with flockenv at revision ``REV`` (checked
out by :class:`baseline.Baseline` into its own process): the 3^3 lock-step batch and one
long-box run, windows alternating (:mod:`windows`, ``es_*``), best of ``--repeats``.

Otherwise each timing stands beside ``engine raw``: the built-in marginal law stepping
the same flock for the same physics steps (burn-in plus episode) with
:class:`flockenv.sim.Simulation`, no env, no policy, no ``xi``. ``overhead`` is the
ratio. The candidates are polynomial laws near the marginal one
(``agents.laws.PolynomialLaw``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import windows  # noqa: E402

from baselines.evaluate import run as eval_run  # noqa: E402
from flockenv.env.config import FlockEnvConfig  # noqa: E402
from flockenv.parallel import set_numba_threads  # noqa: E402
from flockenv.sim import Simulation  # noqa: E402

CONFIG = ROOT / "configs" / "eval" / "flock_v2.yaml"


def raw_seconds(job: dict) -> float:
    """Seconds of the built-in marginal law for the job's burn-in + episode physics steps."""
    cfg = FlockEnvConfig.from_dict(job["env"])
    steps = int(job["burn_in_physics_steps"]) + int(job["steps"]) * cfg.substeps
    sim = Simulation(cfg.warm_sim_config(), seed=int(job["seed"]))
    sim.step(10)  # compile / cache load outside the timing
    t0 = time.perf_counter()
    sim.step(steps)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--candidates", type=int, default=8, help="candidates (popsize)")
    p.add_argument("--seeds", type=int, default=4, help="seeds per size (k_seeds)")
    p.add_argument("--per-job", type=int, default=2, help="3^3 runs timed one by one")
    p.add_argument("--full", action="store_true", help="as the default (run_all.py passes it)")
    p.add_argument("--quick", action="store_true", help="4 candidates x 2 seeds, short episodes")
    p.add_argument("--rev", default=None, help="compare with flockenv at this revision")
    p.add_argument("--repeats", type=int, default=3, help="windows per code (--rev)")
    a = p.parse_args(argv)
    set_numba_threads(1)
    if a.rev:
        return compare(a)
    overrides = []
    if a.quick:
        a.candidates, a.seeds, a.per_job = 4, 2, 1
        overrides = ["episode.min_steps=200", "episode.max_steps=200", "thermalize.policy_time=20"]
    seeds = [990000 + k for k in range(int(a.seeds))]  # never an evaluation or ES seed
    small, large = windows.es_jobs(str(CONFIG), int(a.candidates), seeds, overrides)
    eval_run.run_policy(small[0])  # compile / cache load outside the timings
    rows = []

    t0 = time.perf_counter()
    for j in small[: a.per_job]:
        eval_run.run_policy(j)
    one = (time.perf_counter() - t0) / a.per_job
    t0 = time.perf_counter()
    eval_run.run_policy_batch(small)
    batch = (time.perf_counter() - t0) / len(small)
    raw_small = raw_seconds(small[0])
    rows.append(("3^3 per job", one, raw_small))
    rows.append((f"3^3 lock step ({len(small)} runs)", batch, raw_small))
    t0 = time.perf_counter()
    eval_run.run_policy(large[0])
    sec = time.perf_counter() - t0
    raw_large = raw_seconds(large[0])
    rows.append(("64x4x4 per job", sec, raw_large))
    t0 = time.perf_counter()
    eval_run.run_policy_batch(small, burn_in_xi=True)
    rows.append(
        ("3^3 lock step, scored burn-in", (time.perf_counter() - t0) / len(small), raw_small)
    )
    t0 = time.perf_counter()
    eval_run.run_policy(large[0], burn_in_xi=True)
    rows.append(("64x4x4 per job, scored burn-in", time.perf_counter() - t0, raw_large))
    eval_run.clear_policy_cache()

    print(f"{a.candidates} candidates x {a.seeds} seeds, one thread, per (candidate, seed) run")
    print("| run | s per run | engine raw s | overhead |")
    print("|---|---|---|---|")
    for name, sec, raw in rows:
        print(f"| {name} | {sec:.3f} | {raw:.3f} | {sec / raw:.2f}x |")
    long_s = len(large) * rows[2][1]
    print(
        f"one generation ({len(small) + len(large)} runs, no validation) on one core: "
        f"{len(small) * batch + long_s:.0f} s; one job at a time: {len(small) * one + long_s:.0f} s"
    )
    return 0


def compare(a: argparse.Namespace) -> int:
    """The ``--rev`` mode (module docstring)."""
    from baseline import Baseline

    config = str(CONFIG)
    seeds = [990000 + k for k in range(int(a.seeds))]
    print(
        f"{a.candidates} candidates x {a.seeds} seeds, one thread; baseline: flockenv at "
        f"{a.rev[:12]}; best of {a.repeats} alternating windows"
    )
    print("| run | live s | baseline s | baseline / live |")
    print("|---|---|---|---|")
    with Baseline(a.rev) as base:
        n_small, _ = windows.es_setup("es", config, int(a.candidates), seeds)
        base.call("windows:es_setup", "es", config, int(a.candidates), seeds)
        for label, fn, args in (
            (f"3^3 lock step ({n_small} runs), per run", "es_small_seconds", ("es",)),
            ("64x4x4, one job", "es_large_seconds", ("es", 0)),
        ):
            best = {"live": float("inf"), "base": float("inf")}
            for _ in range(int(a.repeats)):
                best["base"] = min(best["base"], base.call(f"windows:{fn}", *args))
                best["live"] = min(best["live"], getattr(windows, fn)(*args))
            per = n_small if fn == "es_small_seconds" else 1
            e, b = best["live"] / per, best["base"] / per
            print(f"| {label} | {e:.3f} | {b:.3f} | {b / e:.2f}x |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
