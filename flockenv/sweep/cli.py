"""``flockenv sweep CONFIG [key=value ...]``: run a parameter grid into a result store."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    """Add the ``sweep`` arguments to ``parser`` (a new one if ``None``)."""
    p = parser or argparse.ArgumentParser(prog="flockenv sweep", description=__doc__)
    p.add_argument("config", help="sweep YAML (base: sim/run sections, grid:, blocks:)")
    p.add_argument("overrides", nargs="*", help="key=value overrides of the base run")
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument(
        "--workers",
        type=int,
        default=1,
        help="local processes (0 = in this process) or CPUs of a local Ray instance",
    )
    p.add_argument("--address", help="Ray cluster address to join (ray backend)")
    p.add_argument("--threads-per-worker", type=int, default=1, help="numba threads per run")
    p.add_argument("--store", help="store directory (overrides the YAML's store:)")
    p.add_argument("--dry-run", action="store_true", help="list the points and their status")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns 0 when every run is indexed, 1 if some failed, 2 on bad config."""
    from flockenv.config import ConfigError
    from flockenv.sweep.grid import load_sweep
    from flockenv.sweep.runner import run_sweep
    from flockenv.sweep.store import Store

    args = build_parser().parse_args(argv)
    try:
        spec = load_sweep(args.config, store=args.store, overrides=args.overrides)
    except (ConfigError, OSError) as exc:
        print(f"flockenv sweep: configuration error: {exc}", file=sys.stderr)
        return 2
    if args.dry_run:
        store = Store(spec.store)
        indexed = store.entries()
        for p in spec.points:
            state = (
                "done"
                if p.run_id in indexed
                else "checkpoint"
                if store.has_checkpoint(p.run_id)
                else "todo"
            )
            print(f"{p.run_id}  {state:10s}  N={p.sim.N:<7d} {p.params}")
        print(f"{len(spec.points)} points, {sum(p.run_id in indexed for p in spec.points)} done")
        return 0
    report = run_sweep(
        spec,
        backend=args.backend,
        workers=args.workers,
        address=args.address,
        threads_per_worker=args.threads_per_worker,
        progress=not args.quiet,
    )
    print(
        f"sweep {spec.name}: {report.total} points, {report.skipped} already done, "
        f"{report.reindexed} re-indexed, {report.ran} ran, {len(report.failed or {})} failed "
        f"in {report.wall_s:.1f} s; store {spec.store}"
    )
    return 0 if report.ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
