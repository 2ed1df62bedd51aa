"""Baseline evaluation: N = 27 episodes in lock step (``batch: B``) vs one at a time.

The N = 27 runs of ``docs/studies/flock_v1_evaluation/configs/eval/flock_v1_confirm256.yaml``
(both controllers, the first ``--seeds`` seeds, episodes cut to ``--steps`` env steps), through
:func:`baselines.evaluate.run.run_all` in this process with 1 numba thread: ``batch=1`` (the
baseline: :func:`baselines.evaluate.run.run_one` per run) and ``batch=B`` (lock-step batches,
:func:`baselines.evaluate.run.run_batch`). The warm starts are cached before the timed runs,
so the wall times are the episodes'. The two variants alternate for ``reps``
repetitions and are summarised by the median (the machine may be shared). The records
must agree bitwise (wall times aside).

Run: ``python benchmarks/bench_eval_batch.py`` (``--quick``: 2 000-step episodes,
``--seeds S``, ``--batch B``, ``--reps R``, ``--cache DIR``: keep the snapshots there).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from baselines.evaluate import run as eval_run
from baselines.evaluate.config import load_config

STUDY = Path(__file__).resolve().parents[1] / "docs" / "studies" / "flock_v1_evaluation"
CONFIG = STUDY / "configs" / "eval" / "flock_v1_confirm256.yaml"


def _strip(records: list[dict]) -> str:
    return repr([{k: v for k, v in r.items() if not k.startswith("wall_")} for r in records])


def main(argv: list[str] | None = None) -> int:
    """Time both variants; print the medians and their ratio; 1 on a record mismatch."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2000-step episodes")
    parser.add_argument("--full", action="store_true", help="accepted for run_all (same run)")
    parser.add_argument("--seeds", type=int, default=16, help="seeds (x 2 controllers)")
    parser.add_argument("--batch", type=int, default=32, help="episodes per lock-step batch")
    parser.add_argument("--steps", type=int, default=10_000, help="env steps per episode")
    parser.add_argument("--reps", type=int, default=3, help="repetitions of each variant")
    parser.add_argument("--cache", help="snapshot folder (default: a temporary one)")
    args = parser.parse_args(argv)
    steps = 2_000 if args.quick else int(args.steps)
    tmp = tempfile.TemporaryDirectory(prefix="bench-eval-batch-")
    seeds = list(range(1000, 1000 + int(args.seeds)))
    base = [
        "sizes=[3]",
        f"seeds={seeds}",
        f"episode.min_steps={steps}",
        f"episode.max_steps={steps}",
        "workers=1",
        "threads_per_worker=1",
        f"cache_dir={args.cache or tmp.name}",
        f"output={tmp.name}",
    ]
    cfgs = {b: load_config(CONFIG, [*base, f"batch={b}"]) for b in (1, int(args.batch))}
    n_eps = len(eval_run.make_jobs(cfgs[1]))
    print(
        f"evaluation at N = 27: {n_eps} episodes of {steps} steps, batch {args.batch} vs 1, "
        f"1 thread, median of {args.reps}; load average {os.getloadavg()[0]:.2f}"
    )
    eval_run.run_all(cfgs[1], progress=False)  # warm starts (cached) and JIT caches
    walls: dict[int, list[float]] = {b: [] for b in cfgs}
    records: dict[int, str] = {}
    for _ in range(args.reps):
        for b, cfg in cfgs.items():
            t = time.perf_counter()
            records[b] = _strip(eval_run.run_all(cfg, progress=False))
            walls[b].append(time.perf_counter() - t)
    one, many = (float(np.median(walls[b])) for b in cfgs)
    print("| variant | wall s (median) | episodes/s | env-steps/s |")
    print("|---|---:|---:|---:|")
    for name, w in (("batch=1 (baseline)", one), (f"batch={args.batch}", many)):
        print(f"| {name} | {w:.2f} | {n_eps / w:.2f} | {n_eps * steps / w:,.0f} |")
    print(f"\nspeed-up batch={args.batch} / batch=1: **{one / many:.2f}x**")
    rounded = {b: np.round(w, 2).tolist() for b, w in walls.items()}
    print(f"all walls: {rounded}")
    if len(set(records.values())) != 1:
        print("ERROR: batched and one-at-a-time records differ", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
