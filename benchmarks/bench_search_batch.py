"""Law search: one generation's N = 27 episodes, batched vs one job per episode.

The episodes of one generation of ``configs/search/default.yaml`` at its N = 27
size (``popsize`` candidates plus the incumbent, ``seeds_per_size`` episodes each,
``max_cycles`` steps from warm-start snapshots), run by an in-process
:class:`agents.search.eval.Evaluator` with 1 numba thread: ``batched=False`` (the
baseline: one :func:`flockenv.rollout.run_episode` per episode) and ``batched=True``
(one lock-step batch, :func:`flockenv.rollout.run_episodes_batched`). The two
variants alternate for ``reps`` repetitions, each run after a warm-up run in the
same evaluator (JIT caches, envs), and are summarised by the median wall time (the
machine may be shared). The rewards must agree bitwise.

Run: ``python benchmarks/bench_search_batch.py`` (``--quick``: 50-step episodes,
``--reps R``, ``--cache DIR``: keep the snapshots there).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from agents import search as sl
from agents.search.eval import Evaluator

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "search" / "default.yaml"


def main(argv: list[str] | None = None) -> int:
    """Time both variants; print the medians and their ratio; 1 on a reward mismatch."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="50-step episodes")
    parser.add_argument("--full", action="store_true", help="accepted for run_all (same run)")
    parser.add_argument("--reps", type=int, default=5, help="repetitions of each variant")
    parser.add_argument("--cache", help="snapshot folder (default: a temporary one)")
    args = parser.parse_args(argv)
    tmp = tempfile.TemporaryDirectory(prefix="bench-search-batch-")
    overrides = ["sizes=[3]", "workers=1", "threads_per_worker=1", f"output={tmp.name}"]
    overrides.append(f"env.snapshot_dir={args.cache or tmp.name}")
    if args.quick:
        overrides.append("env.max_cycles=50")
    cfg = sl.load_config(CONFIG, overrides)
    rng = np.random.default_rng(0)
    # A generation: popsize candidates around x0 = 0 with sigma0, plus the incumbent.
    dim = cfg.degree
    pop = [rng.normal(0.0, cfg.cma.sigma0, dim) for _ in range(cfg.cma.popsize + 1)]
    policies = [sl.law_policy(cfg, x) for x in pop]
    plan = sl.episode_plan(cfg, 0)
    n_eps = len(policies) * len(plan[0])
    steps = cfg.env_config(cfg.sizes[0]).max_cycles
    print(
        f"law search generation at N = {cfg.sizes[0].N}: {len(policies)} policies x "
        f"{len(plan[0])} episodes = {n_eps} episodes of {steps} steps, 1 thread, median of "
        f"{args.reps}; load average {os.getloadavg()[0]:.2f}"
    )
    with Evaluator(cfg, workers=1) as ev:
        ev.prepare_snapshots()
    walls: dict[bool, list[float]] = {False: [], True: []}
    rewards: dict[bool, np.ndarray] = {}
    for _ in range(args.reps):
        for batched in (False, True):
            with Evaluator(cfg, workers=1, batched=batched) as ev:
                ev.run(policies, plan)  # warm-up: JIT caches, envs
                t = time.perf_counter()
                rewards[batched], _ = ev.run(policies, plan)
                walls[batched].append(time.perf_counter() - t)
    base, fast = (float(np.median(walls[b])) for b in (False, True))
    print("| variant | wall s (median) | episodes/s | env-steps/s |")
    print("|---|---:|---:|---:|")
    for name, w in (("batched=False (baseline)", base), ("batched=True", fast)):
        print(f"| {name} | {w:.3f} | {n_eps / w:.1f} | {n_eps * steps / w:,.0f} |")
    print(f"\nspeed-up batched / unbatched: **{base / fast:.2f}x**")
    print(f"all walls: unbatched {np.round(walls[False], 3)}, batched {np.round(walls[True], 3)}")
    if not np.array_equal(rewards[False], rewards[True]):
        print("ERROR: batched and unbatched rewards differ", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
