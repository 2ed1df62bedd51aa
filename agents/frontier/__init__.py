r"""Correlation against control: families of speed-control laws on one grid of sizes and seeds.

``flockenv frontier CONFIG`` (or ``python -m agents.frontier CONFIG``) runs every
family of :mod:`agents.frontier.config` -- ``linear`` (parameter ``g``), ``quartic``
(``g``) and ``marginal`` (``lam``), each a list of values -- and any learned
controllers over the same boxes and seeds, and asks the paper's question in its
strongest form: *at equal correlation, which law drifts less?* For each controller it
measures

* the correlation ``xi / xi_ref`` in the box with the longest side (``L_max``), with
  ``xi_ref`` the massless reference of that box (``reference: {kind: theory}``: the
  lattice theory; ``{kind: simulated}``: a linear run at tiny ``g`` in the same sweep);
* the drift ``<s>/v0 - 1`` and the variance ``Var(s)/v0^2`` of the group mean speed in
  the box with the fewest birds (``N_min``), where a finite flock's speed moves most;
* first- against second-half means (is the run long enough?).

CLI
---
::

    flockenv frontier CONFIG [--out DIR] [--workers N] [--backend local|ray]
                             [--address ADDR] [--quiet] [key=value ...]

``CONFIG`` is a frontier YAML (``configs/frontier/quick.yaml``: the regime where the
laws separate, ~15 CPU minutes; ``tests/configs/frontier/smoke.yaml``: seconds, for tests);
``key=value`` overrides are dotted for sections
(``seeds=[0]``, ``families.linear=[0.01,0.1]``, ``reference.kind=simulated``). ``--out``
(default: the config's ``out``) receives ``frontier.csv`` (one row per controller and
parameter: :data:`agents.frontier.report.CSV_COLUMNS`), ``frontier.png``,
``frontier.json`` (rows, reference, dominance verdicts, theory curves, config) and
``frontier.md``; the family runs go to the sweep store (``store``, default
``OUT/store``), the learned episodes to ``OUT/learned/``. Everything resumes: rerun the
same command after an interruption and only the missing runs are computed (the CSV is
identical to an uninterrupted run's). Ctrl-C / SIGTERM stop the family sweep cleanly
(exit 130; the runs in flight checkpoint). Exit status 0; 1 if a run failed; 2 for a
bad config (the message names the field), an output that cannot be written, or a
controller spec that does not load.

Modules
-------
=============================  =============================================================
:mod:`agents.frontier`         this overview, :func:`main` and :func:`run`
:mod:`agents.frontier.config`  :class:`FrontierConfig`, :func:`load_config`
:mod:`agents.frontier.runs`    the family sweep and the learned episodes (resumable)
:mod:`agents.frontier.report`  rows, error bars, stationarity, the dominance verdict, files
=============================  =============================================================
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from agents.frontier.config import ConfigError, FrontierConfig, load_config
from agents.frontier.report import (
    frontier_rows,
    markdown,
    reference_xi,
    theory_curves,
    theory_function,
    verdicts,
    write_outputs,
)
from agents.frontier.runs import family_records, run_families, run_learned

#: Exit status of a frontier stopped by SIGINT / SIGTERM (as ``flockenv sweep``).
EXIT_INTERRUPTED = 130


@dataclass(frozen=True)
class FrontierRun:
    """What :func:`run` computed and wrote.

    Attributes:
        rows: the CSV rows.
        reference: the ``xi_ref`` object.
        verdict: the dominance verdicts.
        paths: written files (``csv``, ``json``, ``report``, ``plot``).
        report: the markdown text.
        sweep: the family sweep's :class:`flockenv.sweep.SweepReport`.
        wall_s: seconds of the whole call.
    """

    rows: list[dict[str, Any]]
    reference: dict[str, Any]
    verdict: dict[str, Any]
    paths: dict[str, Path]
    report: str
    sweep: Any
    wall_s: float


class FrontierStopped(RuntimeError):
    """The family sweep was stopped by a signal (or a run failed); nothing was written.

    Attributes:
        sweep: the :class:`flockenv.sweep.SweepReport`.
    """

    def __init__(self, message: str, sweep: Any) -> None:
        super().__init__(message)
        self.sweep = sweep


def with_out(cfg: FrontierConfig, out: str | Path | None) -> FrontierConfig:
    """``cfg`` writing to ``out`` (the store follows unless the config names one)."""
    return cfg if out is None else replace(cfg, out=str(out))


def check_outputs(cfg: FrontierConfig) -> None:
    """Fail before any run on outputs that cannot be written (names the path).

    Raises:
        ConfigError: the output folder or the store is not writable, or a theory
            reference needs a function this flockenv lacks.
    """
    from flockenv.io import check_writable_dir, check_writable_file

    check_writable_dir(cfg.out, "the frontier's output folder (out: / --out)")
    check_writable_dir(cfg.store_dir, "the frontier's sweep store (store:)")
    for name in ("frontier.csv", "frontier.json", "frontier.md", "frontier.png"):
        check_writable_file(Path(cfg.out) / name, f"the frontier output {name}")
    if cfg.reference.kind == "theory":
        theory_function("massless_correlation_length", "reference.kind=theory")


def run(
    cfg: FrontierConfig,
    out: str | Path | None = None,
    *,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: bool = False,
    handle_signals: bool = False,
) -> FrontierRun:
    """The whole ``flockenv frontier`` run: family sweep, learned episodes, files.

    Args:
        cfg: the config.
        out: output folder (default ``cfg.out``).
        backend: ``"local"`` or ``"ray"`` (the family sweep).
        workers: processes (default ``cfg.workers``).
        address: Ray cluster address.
        progress: progress bars on stderr.
        handle_signals: Ctrl-C / SIGTERM stop the sweep cleanly (the CLI's behaviour).

    Returns:
        The rows, verdicts and written paths.

    Raises:
        ConfigError: an output cannot be written or a needed theory function is missing
            (checked before any run).
        FrontierStopped: the sweep was stopped or a run failed (finished runs are kept).
    """
    t0 = time.perf_counter()
    cfg = with_out(cfg, out)
    check_outputs(cfg)
    sweep = run_families(
        cfg,
        backend=backend,
        workers=workers,
        address=address,
        progress=progress,
        handle_signals=handle_signals,
    )
    if sweep.stopped:
        raise FrontierStopped(
            f"stopped: {sweep.finished} of {sweep.total} family runs finished, "
            f"{sweep.remaining} remain",
            sweep,
        )
    if not sweep.ok:
        rid, err = next(iter(sweep.failed.items()))
        raise FrontierStopped(
            f"{len(sweep.failed)} family run(s) failed (e.g. {rid}: {err}; logs in "
            f"{cfg.store_dir / 'logs'})",
            sweep,
        )
    records = family_records(cfg) + run_learned(cfg, cfg.out, workers=workers, progress=progress)
    ref = reference_xi(cfg, records)
    rows = frontier_rows(cfg, records, ref)
    verdict = verdicts(cfg, rows)
    theory = theory_curves(cfg)
    wall = time.perf_counter() - t0
    paths = write_outputs(cfg, cfg.out, rows, ref, verdict, theory)
    return FrontierRun(
        rows=rows,
        reference=ref,
        verdict=verdict,
        paths=paths,
        report=markdown(cfg, rows, ref, verdict),
        sweep=sweep,
        wall_s=wall,
    )


#: A frontier config as the docs name it (``flockenv frontier`` has no default).
EXAMPLE_CONFIG = "configs/frontier/quick.yaml"


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``flockenv frontier`` (``CONFIG`` is checked by :func:`main`).

    ``CONFIG`` is optional to argparse only: ``parse_intermixed_args`` would otherwise
    report the optional ``overrides`` as missing too; :func:`main` names ``CONFIG``.
    """
    from flockenv.config import add_deprecated_aliases

    parser = argparse.ArgumentParser(
        prog="flockenv frontier",
        usage="%(prog)s CONFIG [key=value ...] [--out OUT] [--workers N] "
        "[--backend {local,ray}] [--address ADDRESS] [--quiet]",
        description="Correlation vs control: do marginal laws drift less at equal correlation?",
    )
    parser.add_argument(
        "config", nargs="?", metavar="CONFIG", help=f"frontier YAML (e.g. {EXAMPLE_CONFIG})"
    )
    parser.add_argument("overrides", nargs="*", help="key=value overrides (dotted: seeds=[0])")
    parser.add_argument("--out", help="output folder (default: the config's out)")
    parser.add_argument("--workers", type=int, help="processes (default: the config's workers)")
    parser.add_argument("--backend", choices=("local", "ray"), default="local")
    parser.add_argument("--address", help="Ray cluster address to join (ray backend)")
    parser.add_argument("--quiet", action="store_true", help="no progress bars or report")
    add_deprecated_aliases(parser)  # --output
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``flockenv frontier CONFIG [options] [key=value ...]``; returns the exit status."""
    from flockenv.config import resolve_config

    parser = build_parser()
    args = parser.parse_intermixed_args(argv)
    if args.config is not None and "=" in args.config and not Path(args.config).exists():
        args.overrides.insert(0, args.config)
        args.config = None
    if args.config is None:
        parser.error(
            f"the following argument is required: CONFIG (a frontier YAML, e.g. "
            f"flockenv frontier {EXAMPLE_CONFIG})"
        )
    if args.workers is not None and args.workers < 1:
        print("flockenv frontier: configuration error: --workers must be >= 1", file=sys.stderr)
        return 2
    try:
        cfg = load_config(resolve_config(args.config), args.overrides)
        res = run(
            cfg,
            out=args.out,
            backend=args.backend,
            workers=args.workers,
            address=args.address,
            progress=not args.quiet,
            handle_signals=True,
        )
    except (ConfigError, OSError) as exc:
        print(f"flockenv frontier: configuration error: {exc}", file=sys.stderr)
        return 2
    except FrontierStopped as exc:
        print(f"flockenv frontier: {exc}; rerun the same command to resume", file=sys.stderr)
        return EXIT_INTERRUPTED if exc.sweep.stopped else 1
    if not args.quiet:
        print(res.report.rstrip())
        print(f"\nwrote {', '.join(str(p) for p in res.paths.values())} in {res.wall_s:.1f} s")
    return 0


__all__ = [
    "EXAMPLE_CONFIG",
    "EXIT_INTERRUPTED",
    "FrontierRun",
    "FrontierStopped",
    "build_parser",
    "check_outputs",
    "main",
    "run",
    "with_out",
]
