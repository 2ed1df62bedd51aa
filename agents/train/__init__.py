"""Train one shared PPO speed controller across flock sizes (``flockenv train CONFIG``).

``flockenv train [CONFIG] [key=value ...]`` or ``python -m agents.train`` (:func:`main`).
:mod:`agents.train.config` (every key, :class:`~agents.train.config.TrainConfig`,
``load_config``, the observation standardisation), :mod:`agents.train.run` (the
training: :func:`~agents.train.run.train`, checkpoints and resume, the outputs; its
docstring documents the config, the outputs and the TensorBoard scalars).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from flockenv.config import ConfigError, add_deprecated_aliases


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``flockenv train`` (deprecated spellings: :mod:`flockenv.config`)."""
    from agents.train.config import DEFAULT_CONFIG_NAME

    p = argparse.ArgumentParser(prog="flockenv train", description=__doc__.split("\n\n")[0])
    p.add_argument("config", nargs="?", default=None, help=f"YAML (default {DEFAULT_CONFIG_NAME})")
    p.add_argument("overrides", nargs="*", help="key=value (ppo.n_steps=32, env.T=0.02)")
    p.add_argument("--out", help="output directory (overrides output=)")
    p.add_argument(
        "--restart", action="store_true", help="start over, discarding checkpoints and outputs"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_deprecated_aliases(p)  # --output, --no-resume
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """``flockenv train [CONFIG] [key=value ...] [--out DIR] [--restart] [--quiet]``.

    Returns:
        0 when the run is finished, 2 for a bad config (one line naming the key), 130 when
        SIGINT/SIGTERM stopped it (after writing a checkpoint: rerun to resume).
    """
    from agents.train import run
    from agents.train.config import load_config
    from flockenv.io import check_writable_dir

    args = build_parser().parse_args(argv)
    if args.config is not None and "=" in args.config and not Path(args.config).exists():
        args.overrides.insert(0, args.config)
        args.config = None
    try:
        overrides = list(args.overrides) + ([f"output={args.out}"] if args.out else [])
        cfg = load_config(args.config, overrides)
        check_writable_dir(cfg.output, "output (the training run folder)")
        path = run.train(cfg, progress=not args.quiet, resume=not args.restart)
    except ConfigError as exc:
        print(f"flockenv train: configuration error: {exc}", file=sys.stderr)
        return 2
    except run.TrainInterrupted as exc:
        print(f"flockenv train: {exc}", file=sys.stderr)
        return run.EXIT_INTERRUPTED
    print(run.report(path))
    return 0


__all__ = ["build_parser", "main"]
