r"""Rank the baseline speed controllers -- and any policy -- on the flock environment.

``flockenv evaluate configs/eval/baselines.yaml [key=value ...] [--out DIR] [--resume]
[--policy SPEC ...]`` (or ``python -m baselines.evaluate``) runs every controller of the
config on every flock size and seed, in up to ``workers`` processes with a progress bar,
and writes the ranking and its tables to ``--out`` (default: the config's ``output``). A
controller's score is the mean over sizes of its mean over seeds.

``--policy SPEC`` (repeatable; or a ``policies:`` list in the config) puts a policy that
is not a built-in law beside them, on the same sizes and seeds: a PPO run folder
(``runs/ppo/x``, with ``model.zip``), a law file of the law search (``law.json``) or an
importable ``module:callable`` (a function ``obs (N, k) -> forces (N, 1)``, or a factory
whose first parameter is named ``env``, called with each run's env;
:mod:`baselines.policy_spec`). A policy starts from the reference controller's warm
start and burns in under itself before the measured episode (the protocol in
:mod:`baselines.evaluate.run`). The printed report has the leaderboard: reward ± seed noise,
per size, and the difference from the reference paired by seed. In Python,
:func:`baselines.score.score` does the same for one policy::

    flockenv evaluate configs/eval/flock_v2.yaml --policy runs/ppo/x --policy mypkg.mod:ctrl

Every run's record is appended to ``<out>/runs.jsonl`` as it finishes, so an interrupted
evaluation loses no finished run: ``--resume`` (same ``--out``) keeps the records of the jobs
that did not change and runs the others -- the rest of an interrupted evaluation, or only the
new policies or seeds of an extended one (:func:`~baselines.evaluate.run.run_all`).

The evaluation is split by reason to change:

=================================  ==============================================================
:mod:`baselines.evaluate.config`   what runs: :class:`EvalConfig` (controllers and policies x
                                   sizes x seeds), :class:`EpisodeSpec`,
                                   :class:`ThermalizeSpec`, :class:`SizeSpec`,
                                   :func:`load_config`
:mod:`baselines.policy_spec`       what a policy is: specs (PPO run, law file,
                                   ``module:callable``), loading, output checks
:mod:`baselines.evaluate.run`      how it runs: :func:`make_jobs`, :func:`run_one` (warm start
                                   + one :func:`flockenv.rollout.run_episode`),
                                   :func:`run_batch` / :func:`batches` (episodes of one size
                                   in lock step, ``batch:``), :func:`run_policy` (a policy's
                                   start, burn-in and episode), :func:`run_all`
                                   (:func:`flockenv.parallel.run_jobs`); the protocol of one
                                   run is in its docstring
:mod:`baselines.evaluate.report`   what it reports: :func:`aggregate`, :func:`summarize`,
                                   :func:`reference_checks`, :func:`leaderboard`,
                                   :func:`weight_window`, :func:`markdown_report`,
                                   :func:`plot`, :func:`write_reports` (the output files)
:mod:`baselines.score`             :func:`~baselines.score.score`: the same from Python
:mod:`baselines.evaluate`          the command line (:func:`main`); re-exports the names above
=================================  ==============================================================

``--output`` is a deprecated alias of ``--out`` (it still works, with a
``DeprecationWarning`` and one line on stderr).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from baselines.evaluate.config import (
    DEFAULT_CONFIG,
    EpisodeSpec,
    EvalConfig,
    SizeSpec,
    ThermalizeSpec,
    load_config,
)
from baselines.evaluate.report import (
    SUMMARY_KEYS,
    TABLE_KEYS,
    aggregate,
    leaderboard,
    leaderboard_markdown,
    markdown_report,
    paired_se,
    plot,
    reference_checks,
    summarize,
    weight_window,
    write_reports,
)
from baselines.evaluate.run import (
    batches,
    clear_policy_cache,
    make_jobs,
    policy_run_config,
    probe_policies,
    run_all,
    run_batch,
    run_one,
    run_policy,
    run_policy_batch,
)
from baselines.policy_spec import PolicyError
from flockenv.config import ConfigError, add_deprecated_aliases, resolve_config
from flockenv.io import check_writable_dir


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="flockenv evaluate",
        description="Rank the baseline speed controllers, and policies beside them, on the "
        "task's protocol (same sizes and seeds; leaderboard with paired seed noise).",
    )
    parser.add_argument(
        "config",
        nargs="?",
        default=str(DEFAULT_CONFIG),
        help="evaluation YAML (default: configs/eval/baselines.yaml)",
    )
    parser.add_argument(
        "overrides",
        nargs="*",
        help="key=value overrides, dotted for sections (workers=1, env.T=0.02)",
    )
    parser.add_argument("--out", help="output folder (overrides `output`)")
    parser.add_argument(
        "--no-cache",
        action="store_true",
        help="thermalise in a temporary cache (timings from scratch)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument(
        "--policy",
        action="append",
        default=[],
        metavar="SPEC",
        help="a policy to score beside the controllers (repeatable): a PPO run folder "
        "(model.zip), a law .json, or module:callable (obs (N, k) -> forces (N, 1), or a "
        "factory f(env) returning one); it starts from the reference's warm start and burns "
        "in under itself (thermalize.policy_time)",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue an earlier evaluation in its output folder: the runs its runs.jsonl "
        "recorded for unchanged jobs are kept, the others run (a job changes with the config, "
        "its seed, or a policy's files)",
    )
    add_deprecated_aliases(parser)  # --output: the old spelling of --out
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``flockenv evaluate [CONFIG] [key=value ...] [--out DIR]``; returns the exit status."""
    # Intermixed: overrides may follow flags (``--quiet workers=1``).
    args = _parser().parse_intermixed_args(argv)
    if args.config is not None and "=" in args.config and not Path(args.config).exists():
        args.overrides.insert(0, args.config)
        args.config = str(DEFAULT_CONFIG)
    if args.policy and "" not in sys.path and os.getcwd() not in sys.path:
        # module:callable resolves as under `python -m`: from the working directory too
        # (the `flockenv` console script does not put it on the path).
        sys.path.insert(0, os.getcwd())
    tmp = None
    try:
        overrides = list(args.overrides)
        out = args.out
        if out:
            overrides.append(f"output={out}")
        if args.no_cache:
            tmp = tempfile.TemporaryDirectory(prefix="flockenv-snapshots-")
            overrides.append(f"cache_dir={tmp.name}")
        cfg = load_config(resolve_config(args.config), overrides, policies=args.policy)
        check_writable_dir(cfg.output, "output (the evaluation report)")
    except (ConfigError, OSError) as exc:
        print(f"flockenv evaluate: configuration error: {exc}", file=sys.stderr)
        if tmp is not None:
            tmp.cleanup()
        return 2
    try:
        t0 = time.perf_counter()
        records = run_all(cfg, progress=not args.quiet, resume=args.resume)
        wall = time.perf_counter() - t0
        paths = write_reports(cfg, records, wall)
    except (PolicyError, ConfigError) as exc:
        # A policy that cannot be loaded or returns a bad output (shape, NaN), or a
        # --resume of other jobs.
        what = "resume error" if str(exc).startswith("resume:") else "policy error"
        print(f"flockenv evaluate: {what}: {exc}", file=sys.stderr)
        return 2
    finally:
        if tmp is not None:
            tmp.cleanup()
    text = paths["md"].read_text(encoding="utf-8")
    print(text.split("## Controller x N")[0].rstrip())
    print(f"\nwrote {', '.join(str(p) for p in paths.values())}")
    return 0


__all__ = [
    "DEFAULT_CONFIG",
    "SUMMARY_KEYS",
    "TABLE_KEYS",
    "EpisodeSpec",
    "EvalConfig",
    "SizeSpec",
    "ThermalizeSpec",
    "aggregate",
    "batches",
    "clear_policy_cache",
    "leaderboard",
    "leaderboard_markdown",
    "load_config",
    "main",
    "make_jobs",
    "markdown_report",
    "paired_se",
    "plot",
    "policy_run_config",
    "probe_policies",
    "reference_checks",
    "run_all",
    "run_batch",
    "run_one",
    "run_policy",
    "run_policy_batch",
    "summarize",
    "weight_window",
    "write_reports",
]
