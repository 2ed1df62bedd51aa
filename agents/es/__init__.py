"""Group-level evolution strategies whose fitness is the task's evaluation.

``flockenv search-es CONFIG [key=value ...]`` or ``python -m agents.es`` (:func:`main`):
CMA-ES (pycma) over a shared speed law (``poly``), a small MLP of the bird's own speed
(``mlp``) or the PPO runs' actor network (``actor``), every candidate scored by the
evaluation's policy path on seeds its generation shares.
:mod:`agents.es.config` (keys, seed scheme), :mod:`agents.es.fitness` (fitness,
families), :mod:`agents.es.actor` (the actor family), :mod:`agents.es.run` (loop,
stopping rule, resume), :mod:`agents.es.report` (a run's outputs and table),
:mod:`agents.es.curves` (several runs' learning curves, the seeds as bands, beside
baselines scored on the same validation seeds).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from flockenv.config import ConfigError, add_deprecated_aliases, resolve_config


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``flockenv search-es``."""
    p = argparse.ArgumentParser(prog="flockenv search-es", description=__doc__.splitlines()[0])
    p.add_argument(
        "config", nargs="?", metavar="CONFIG", help="an ES config (e.g. configs/es/smoke.yaml)"
    )
    p.add_argument("overrides", nargs="*", help="key=value overrides (e.g. max_generations=2)")
    p.add_argument("--out", help="output folder (overrides `output`)")
    p.add_argument("--quiet", action="store_true", help="no line per generation")
    p.add_argument(
        "--backend",
        choices=("local", "ray"),
        help="where candidates run (overrides `backend`): local processes or Ray tasks",
    )
    p.add_argument("--address", help="Ray cluster address to join (overrides `address`)")
    add_deprecated_aliases(p)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """``flockenv search-es CONFIG [key=value ...] [--out DIR] [--quiet] [--backend B]``."""
    from agents.es.config import load_config
    from agents.es.run import run_es

    parser = build_parser()
    args = parser.parse_args(argv)
    if args.config is None:  # named here: argparse would list the optional overrides too
        parser.error("the following argument is required: CONFIG (e.g. configs/es/smoke.yaml)")
    overrides = [*args.overrides, *([f"output={args.out}"] if args.out else [])]
    if args.backend:
        overrides.append(f"backend={args.backend}")
    if args.address:
        overrides.append(f"address={args.address}")
    try:
        cfg = load_config(resolve_config(args.config), overrides)
        summ = run_es(cfg, progress=not args.quiet)
    except ConfigError as exc:
        print(f"flockenv search-es: configuration error: {exc}", file=sys.stderr)
        return 2
    print(
        f"{summ['family']}: {summ['generations']} generations, {summ['stopping_reason']}; "
        f"outputs in {cfg.output}"
    )
    return 0


__all__ = ["build_parser", "main"]
