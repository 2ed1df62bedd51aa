"""``flockenv sweep CONFIG [key=value ...]``: run a parameter grid into a result store.

Ctrl-C (SIGINT) or SIGTERM stops the sweep cleanly: nothing more is started, the runs in
flight write a checkpoint (or finish), every finished run is indexed, and one line on
stderr says how many runs finished, how many remain and the command that resumes the
sweep (the same command line); the exit code is 130. ``--table`` prints the store's index
for the sweep's points without running anything.
"""

from __future__ import annotations

import argparse
import shlex
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from flockenv.config import add_deprecated_aliases

#: Exit code of a sweep stopped by SIGINT or SIGTERM (as ``flockenv simulate``).
EXIT_INTERRUPTED = 130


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
    p.add_argument("--threads", type=int, default=1, help="numba threads per run (per worker)")
    p.add_argument("--store", help="store directory (overrides the YAML's store:)")
    p.add_argument("--dry-run", action="store_true", help="list the points and their status")
    p.add_argument(
        "--table",
        action="store_true",
        help="print the index as a table (grid values, N, summary, wall time) and the "
        "finished/missing counts; runs nothing",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_deprecated_aliases(p)  # --threads-per-worker
    return p


def resume_command(args: Sequence[str]) -> str:
    """The command line that reruns this sweep: the one that started it, if it can be told.

    ``sys.orig_argv`` when its tail is ``args`` (``python -m flockenv.sweep ...`` as typed,
    ``flockenv sweep ...`` for the console script), else ``flockenv sweep <args>``.
    """
    args = list(args)
    orig = list(getattr(sys, "orig_argv", None) or [])
    head: list[str] = ["flockenv", "sweep"]
    if args and len(orig) > len(args) and orig[-len(args) :] == args:
        head = orig[: -len(args)]
        if len(head) >= 2 and Path(head[1]).name == "flockenv":  # the console script
            head = ["flockenv", *head[2:]]
    return shlex.join([*head, *args])


def _signal_name(signum: int | None) -> str:
    try:
        return signal.Signals(signum).name
    except (TypeError, ValueError):
        return "a signal"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; 0 when every run is indexed, 1 if some failed, 2 on bad config, 130 stopped."""
    argv = list(sys.argv[1:] if argv is None else argv)
    loaded: dict[str, Any] = {}
    try:
        return _main(argv, loaded)
    except KeyboardInterrupt:  # before (or outside) the sweep's own signal handlers
        counts = ""
        spec = loaded.get("spec")
        if spec is not None:
            from flockenv.sweep.store import Store

            done = sum(p.run_id in Store(spec.store).entries() for p in spec.points)
            counts = (
                f": {done} of {len(spec.points)} runs finished, {len(spec.points) - done} remain"
            )
        print(
            f"flockenv sweep: interrupted{counts}; resume with: {resume_command(argv)}",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED


def _main(argv: list[str], loaded: dict[str, Any]) -> int:
    from flockenv.config import ConfigError, resolve_config
    from flockenv.io import check_writable_dir
    from flockenv.sweep.grid import load_sweep
    from flockenv.sweep.runner import run_sweep
    from flockenv.sweep.store import Store

    args = build_parser().parse_args(argv)
    try:
        spec = load_sweep(resolve_config(args.config), store=args.store, overrides=args.overrides)
    except (ConfigError, OSError) as exc:
        print(f"flockenv sweep: configuration error: {exc}", file=sys.stderr)
        return 2
    loaded["spec"] = spec
    if args.table:
        from flockenv.sweep.table import sweep_table

        print(sweep_table(spec))
        return 0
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
    try:
        check_writable_dir(spec.store, "the sweep store (store: / --store)")
    except ConfigError as exc:
        print(f"flockenv sweep: configuration error: {exc}", file=sys.stderr)
        return 2
    report = run_sweep(
        spec,
        backend=args.backend,
        workers=args.workers,
        address=args.address,
        threads_per_worker=args.threads,
        progress=not args.quiet,
        handle_signals=True,
    )
    if report.stopped:
        print(
            f"flockenv sweep: stopped by {_signal_name(report.stopped_by)}: "
            f"{report.finished} of {report.total} runs finished, {report.remaining} remain; "
            f"resume with: {resume_command(argv)}",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    print(
        f"sweep {spec.name}: {report.total} points, {report.skipped} already done, "
        f"{report.reindexed} re-indexed, {report.ran} ran, {len(report.failed or {})} failed "
        f"in {report.wall_s:.1f} s; store {spec.store}"
    )
    return 0 if report.ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
