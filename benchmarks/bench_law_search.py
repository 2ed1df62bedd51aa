"""Law-search throughput: episodes/s of the CMA-ES objective with 1 and 2 worker processes.

One population of candidate laws (the first ``popsize`` candidates CMA-ES asks for on
the chosen search config; default ``configs/search/default.yaml``: sizes 3, 4, 6,
500-step episodes, ``substeps = 10``) is evaluated on the episodes of one generation by
:class:`agents.search.Evaluator` with ``workers = 1`` (in-process) and ``workers =
2`` (spawned pool), in the same run, interleaved ``--repeats`` times; the best rate of
each is reported with the speedup 2 workers / 1 worker. Pool start-up and warm-start
snapshots are excluded (a warm-up round per evaluator loads the JIT caches and builds
the envs); the rewards of both evaluators must be identical (checked). The load
average is printed before and after: other jobs on the machine lower the speedup.

Run: ``python benchmarks/bench_law_search.py`` (``--quick`` for a < 1 min smoke run,
``--json out.json`` to save the numbers, ``--config`` for another search config).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

# `agents` and `baselines` are top-level folders of the repository: importable from its root.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents import search as sl  # noqa: E402

DEFAULT = Path(__file__).resolve().parents[1] / "configs" / "search" / "default.yaml"
QUICK = [
    "sizes=[3, 4]",
    "seeds_per_size=2",
    "env.max_cycles=100",
    "env.warm_start_time=5.0",
    "env.n_snapshots=2",
    "cma.popsize=4",
]


def _population(cfg: sl.SearchConfig) -> list[list[float]]:
    state = sl.new_state(cfg)
    with sl.global_numpy_state(state):
        return [list(map(float, x)) for x in state["es"].ask()]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short smoke run (< 1 min)")
    parser.add_argument("--config", default=str(DEFAULT), help="search YAML")
    parser.add_argument("--repeats", type=int, help="timed rounds per worker count")
    parser.add_argument("--cache", help="snapshot cache folder (default: the env's cache)")
    parser.add_argument("--json", help="write the numbers to this file")
    args = parser.parse_args()
    repeats = args.repeats or (1 if args.quick else 2)
    tmp = tempfile.TemporaryDirectory(prefix="bench-law-search-")
    overrides = [f"output={tmp.name}"]
    if args.quick:
        overrides += QUICK
    if args.cache:
        overrides.append(f"env.snapshot_dir={args.cache}")
    cfg = sl.load_config(args.config, overrides)
    pop = _population(cfg)
    policies = [sl.law_policy(cfg, x) for x in pop]
    plan = sl.episode_plan(cfg, 0)
    warm = sl.episode_plan(cfg, 1, per_size=2)
    n_eps = len(policies) * sum(len(p) for p in plan)
    load0 = os.getloadavg()
    print(
        f"law search: {len(policies)} candidates x {len(plan)} sizes "
        f"({', '.join(s.label for s in cfg.sizes)}) x {len(plan[0])} episodes = {n_eps} "
        f"episodes of {cfg.env_config(cfg.sizes[0]).max_cycles} steps per round; "
        f"{repeats} round(s); load average {load0[0]:.2f}"
    )
    t = time.perf_counter()
    with sl.Evaluator(cfg, workers=1) as ev:
        ev.prepare_snapshots()
    print(f"snapshots ready in {time.perf_counter() - t:.1f} s")
    rates: dict[int, list[float]] = {1: [], 2: []}
    startup: dict[int, float] = {}
    rewards: dict[int, np.ndarray] = {}
    for _ in range(repeats):
        for workers in (1, 2):
            t = time.perf_counter()
            with sl.Evaluator(cfg, workers=workers) as ev:
                ev.run(policies[:1], warm)  # warm-up: JIT caches, envs
                startup[workers] = time.perf_counter() - t
                t = time.perf_counter()
                r, _ = ev.run(policies, plan)
                wall = time.perf_counter() - t
            rates[workers].append(n_eps / wall)
            rewards[workers] = r
            print(f"  workers={workers}: {n_eps / wall:7.2f} episodes/s ({wall:.1f} s)")
    if not np.array_equal(rewards[1], rewards[2]):
        print("ERROR: 1 and 2 workers gave different rewards", file=sys.stderr)
        return 1
    best = {w: max(v) for w, v in rates.items()}
    load1 = os.getloadavg()
    speedup = best[2] / best[1]
    print(
        f"episodes/s: 1 worker {best[1]:.2f}, 2 workers {best[2]:.2f}; speedup {speedup:.2f}x "
        f"(rewards identical); pool start-up + warm-up {startup[2]:.1f} s; "
        f"load average {load1[0]:.2f} after"
    )
    if args.json:
        Path(args.json).write_text(
            json.dumps(
                {
                    "config": args.config,
                    "quick": args.quick,
                    "episodes_per_round": n_eps,
                    "sizes": [s.label for s in cfg.sizes],
                    "max_cycles": cfg.env_config(cfg.sizes[0]).max_cycles,
                    "episodes_per_s": {str(w): v for w, v in rates.items()},
                    "best_episodes_per_s": {str(w): v for w, v in best.items()},
                    "speedup": speedup,
                    "startup_s": {str(w): v for w, v in startup.items()},
                    "loadavg_before": load0,
                    "loadavg_after": load1,
                    "cpu_count": os.cpu_count(),
                    "machine": platform.platform(),
                    "python": platform.python_version(),
                },
                indent=2,
            )
            + "\n"
        )
    tmp.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
