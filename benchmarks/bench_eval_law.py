"""What one flock_v1 evaluation of one law costs, before and after the engine work.

    python benchmarks/bench_eval_law.py [--quick] [--threads 1 2] [--rev REV]

A learned law is scored by the task's evaluation (``configs/eval/flock_v2.yaml``, the
protocol ``flockenv evaluate`` runs on flock_v1): from the reference's warm start, a
200-time-unit burn-in under the law, then the measured episode (2000 time units at
3^3, 200 at 64 x 4 x 4). This benchmark times exactly that run -- one
:func:`baselines.evaluate.run.run_policy` per size and seed, the law being the marginal
law ``lam = 0.01`` run as a policy (``baseline:marginal:lam=0.01``, what the ES and the
final evaluation score) -- for the live code and for flockenv at ``--rev`` (default
:data:`bench_engine_rev.ENGINE_BEFORE`, main before the issue "the engine at four times
an independent reference"), checked out by :class:`baseline.Baseline` into its own
process. Warm starts and one run of each job happen before any timing. Windows
alternate; the best of ``--repeats`` is kept for each, so the ratio holds on a loaded
machine where absolute times do not. The records of the two codes are the same bitwise
(the engine is bitwise unchanged); only the wall time is compared.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numba

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

import windows  # noqa: E402
from baseline import Baseline  # noqa: E402
from bench_engine_rev import ENGINE_BEFORE  # noqa: E402

CONFIG = str(HERE.parent / "configs" / "eval" / "flock_v2.yaml")
POLICY = "baseline:marginal:lam=0.01"
#: Never an evaluation, confirmation or ES seed.
SEEDS = [990100]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    p.add_argument("--rev", default=ENGINE_BEFORE, help="the baseline revision")
    p.add_argument("--repeats", type=int, default=3, help="windows per code")
    p.add_argument("--full", action="store_true", help="as the default (run_all.py passes it)")
    p.add_argument("--quick", action="store_true", help="one thread count, one window each")
    a = p.parse_args(argv)
    if a.quick:
        a.threads, a.repeats = a.threads[:1], 1
    print(
        f"{POLICY} through the evaluation ({Path(CONFIG).name}), seed {SEEDS[0]}, "
        f"best of {a.repeats} windows"
    )
    print(f"baseline: flockenv at {a.rev[:12]}")
    print("| run | threads | live s | baseline s | baseline / live |")
    print("|---|---|---|---|---|")
    with Baseline(a.rev) as base:
        for threads in a.threads:
            numba.set_num_threads(threads)
            labels = windows.eval_setup("law", CONFIG, POLICY, SEEDS)
            base.call("windows:eval_setup", "law", CONFIG, POLICY, SEEDS)
            for i, label in enumerate(labels):
                best = {"live": float("inf"), "base": float("inf")}
                for _ in range(a.repeats):
                    best["base"] = min(best["base"], base.call("windows:eval_seconds", "law", i))
                    best["live"] = min(best["live"], windows.eval_seconds("law", i))
                e, b = best["live"], best["base"]
                print(f"| {label} | {threads} | {e:.2f} | {b:.2f} | {b / e:.2f}x |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
