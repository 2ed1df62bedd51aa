r"""Rank the baseline speed controllers on the flock environment (the command line).

``flockenv evaluate configs/eval/baselines.yaml [key=value ...] [--out DIR]`` (or
``python -m baselines.evaluate``) runs every controller of the config on every flock
size and seed, in up to ``workers`` processes with a progress bar, and writes the
ranking and its tables to ``--out`` (default: the config's ``output``). A controller's
score is the mean over sizes of its mean over seeds.

The evaluation is split by reason to change:

==============================  ==========================================================
:mod:`baselines.eval_config`    what runs: :class:`EvalConfig` (controllers x sizes x
                                seeds), :class:`EpisodeSpec`, :class:`ThermalizeSpec`,
                                :class:`SizeSpec`, :func:`load_config`
:mod:`baselines.eval_run`       how it runs: :func:`make_jobs`, :func:`run_one` (warm start
                                + one :func:`flockenv.rollout.run_episode`),
                                :func:`run_batch` / :func:`batches` (episodes of one size
                                in lock step, ``batch:``), :func:`run_all`
                                (:func:`flockenv.parallel.run_jobs`); the protocol of one
                                run is in its docstring
:mod:`baselines.eval_report`    what it reports: :func:`aggregate`, :func:`summarize`,
                                :func:`reference_checks`, :func:`weight_window`,
                                :func:`markdown_report`, :func:`plot`,
                                :func:`write_reports` (the output files)
:mod:`baselines.evaluate`       the command line (:func:`main`); re-exports the names above
==============================  ==========================================================

``--output`` is a deprecated alias of ``--out`` (it still works, with a
``FutureWarning``).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

from baselines.eval_config import (
    DEFAULT_CONFIG,
    EpisodeSpec,
    EvalConfig,
    SizeSpec,
    ThermalizeSpec,
    load_config,
)
from baselines.eval_report import (
    SUMMARY_KEYS,
    TABLE_KEYS,
    aggregate,
    markdown_report,
    plot,
    reference_checks,
    summarize,
    weight_window,
    write_reports,
)
from baselines.eval_run import batches, make_jobs, run_all, run_batch, run_one
from flockenv.config import ConfigError
from flockenv.io import check_writable_dir


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="flockenv evaluate", description="Rank the baseline speed controllers."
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
        "--output", dest="output_deprecated", help="deprecated alias of --out", metavar="OUT"
    )
    parser.add_argument(
        "--no-cache",
        action="store_true",
        help="thermalise in a temporary cache (timings from scratch)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


def _out_folder(args: argparse.Namespace) -> str | None:
    """``--out``, or the deprecated ``--output`` (with a ``FutureWarning``)."""
    if args.output_deprecated is None:
        return args.out
    warnings.warn(
        "flockenv evaluate: --output is deprecated, use --out", FutureWarning, stacklevel=3
    )
    if args.out is not None and args.out != args.output_deprecated:
        raise ConfigError(
            f"--out {args.out!r} and --output {args.output_deprecated!r} disagree: give --out only"
        )
    return args.output_deprecated


def main(argv: Sequence[str] | None = None) -> int:
    """``flockenv evaluate [CONFIG] [key=value ...] [--out DIR]``; returns the exit status."""
    # Intermixed: overrides may follow flags (``--quiet workers=1``).
    args = _parser().parse_intermixed_args(argv)
    if args.config is not None and "=" in args.config and not Path(args.config).exists():
        args.overrides.insert(0, args.config)
        args.config = str(DEFAULT_CONFIG)
    tmp = None
    try:
        overrides = list(args.overrides)
        out = _out_folder(args)
        if out:
            overrides.append(f"output={out}")
        if args.no_cache:
            tmp = tempfile.TemporaryDirectory(prefix="flockenv-snapshots-")
            overrides.append(f"cache_dir={tmp.name}")
        cfg = load_config(args.config, overrides)
        check_writable_dir(cfg.output, "output (the evaluation report)")
    except (ConfigError, OSError) as exc:
        print(f"flockenv evaluate: configuration error: {exc}", file=sys.stderr)
        if tmp is not None:
            tmp.cleanup()
        return 2
    try:
        t0 = time.perf_counter()
        records = run_all(cfg, progress=not args.quiet)
        wall = time.perf_counter() - t0
        paths = write_reports(cfg, records, wall)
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
    "load_config",
    "main",
    "make_jobs",
    "markdown_report",
    "plot",
    "reference_checks",
    "run_all",
    "run_batch",
    "run_one",
    "summarize",
    "weight_window",
    "write_reports",
]

if __name__ == "__main__":
    raise SystemExit(main())
