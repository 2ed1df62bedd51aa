"""Command line: ``flockenv simulate | sweep | reproduce | evaluate ...``."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence


def _simulate(args: argparse.Namespace) -> int:
    from flockenv.config import ConfigError
    from flockenv.simulate import RunInterrupted, load_result, load_run_configs, simulate, summarize

    try:
        sim_cfg, run_cfg = load_run_configs(args.config, args.overrides)
        if args.out:
            from dataclasses import replace

            run_cfg = replace(run_cfg, output=args.out)
        path = simulate(
            sim_cfg,
            run_cfg,
            progress=not args.quiet,
            resume=not args.no_resume,
            overwrite=args.overwrite,
        )
    except ConfigError as exc:
        print(f"flockenv simulate: configuration error: {exc}", file=sys.stderr)
        return 2
    except RunInterrupted as exc:
        print(f"flockenv simulate: {exc}", file=sys.stderr)
        return 130
    summary = summarize(load_result(path))
    print(f"wrote {path}")
    print("  " + "  ".join(f"{k}={v:.4g}" for k, v in summary.items()))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``flockenv`` command."""
    argv = list(sys.argv[1:] if argv is None else argv)
    # These subcommands own their parsers (and their --help).
    delegated = {
        "sweep": "flockenv.sweep.cli",
        "reproduce": "flockenv.paper.reproduce",
        "evaluate": "baselines.evaluate",
        "train": "agents.train_ppo",
        "search-law": "agents.search_law",
        "analyze": "agents.analyze",
        "experiment": "agents.experiment",
    }
    if argv[:1] and argv[0] in delegated:
        import importlib

        return int(importlib.import_module(delegated[argv[0]]).main(argv[1:]) or 0)
    parser = argparse.ArgumentParser(prog="flockenv", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("simulate", help="run one simulation from a YAML config")
    p.add_argument(
        "config",
        nargs="?",
        default=None,
        help="YAML with sim:/run: sections (default: the embedded defaults)",
    )
    p.add_argument("overrides", nargs="*", help="key=value overrides (sim.T=0.02, run.steps=100)")
    p.add_argument("--out", help="output .npz path (overrides run.output)")
    p.add_argument("--no-resume", action="store_true", help="ignore an existing checkpoint")
    p.add_argument("--overwrite", action="store_true", help="recompute even if the output exists")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--threads", type=int, help="numba threads (default: all cores)")
    sub.add_parser("sweep", help="run a parameter grid into a result store: flockenv sweep CONFIG")
    sub.add_parser(
        "reproduce", help="reproduce the paper's Fig. 3/4: flockenv reproduce fig3 --scale quick"
    )
    sub.add_parser(
        "evaluate",
        help="rank the baseline speed controllers: flockenv evaluate [configs/eval/baselines.yaml]",
    )
    sub.add_parser("train", help="train a shared PPO speed controller: flockenv train CONFIG")
    sub.add_parser(
        "search-law", help="CMA-ES search of a parametric speed law: flockenv search-law CONFIG"
    )
    sub.add_parser(
        "analyze",
        help="is a controller marginal? flockenv analyze MODEL_OR_LAW (or baseline:linear:g=0.01)",
    )
    sub.add_parser(
        "experiment",
        help="train PPO + search laws + analyse both: flockenv experiment [CONFIG]",
    )
    args = parser.parse_args(argv)
    if args.config is not None and "=" in args.config:
        # `flockenv simulate T=0.02` : an override, not a file.
        args.overrides.insert(0, args.config)
        args.config = None
    if getattr(args, "threads", None):
        import numba

        numba.set_num_threads(args.threads)
    os.environ.setdefault("PYTHONHASHSEED", "0")
    if args.command == "simulate":
        return _simulate(args)
    return 1  # pragma: no cover - argparse enforces the choices


if __name__ == "__main__":
    raise SystemExit(main())
