r"""Is a speed controller marginal? Shape of its force law and its flock on the paper's axes.

``flockenv analyze SPEC [SPEC ...]`` (or ``python -m agents.analyze``) takes any
controller that :func:`agents.policies.load_policy` reads -- a PPO run directory or
``model.zip``, a searched law ``.json`` (:mod:`agents.laws`) or a baseline by name
(``baseline:linear:g=0.01``, ``baseline:marginal:lam=0.1``, ``baseline:quartic:g=0.1``,
``baseline:zero``) -- and measures

1. the **force law** ``f(v)`` it applies along a bird's velocity, probed over
   ``v in [0.5, 1.5] v0`` with the other observation features at their typical in-flock
   values, and how much ``f`` depends on those other features;
2. its **shape**: which of three polynomial families (linear, quartic, marginal)
   describes ``f`` best (AIC/BIC), its slope at ``v0``, its cubic coefficient, its
   asymmetry and a **marginality index** in ``[0, 1]``;
3. (unless ``--no-eval``) the flock it produces, next to baselines run on the same
   env: the group speed ``s / v0`` vs ``N``, the correlation length ``xi / L`` vs ``L``
   and the single-bird speed distribution, at flock sizes not used in training.

CLI
---
::

    python -m agents.analyze SPEC [SPEC ...] [--config YAML] [key=value ...]
                             [--json PATH] [--plot PATH] [--out DIR] [--no-eval] [--quiet]

``--config`` defaults to ``configs/analyze/default.yaml``; ``key=value`` overrides are
dotted for sections (``workers=1``, ``evaluation.seeds=[0]``, ``env.T=0.02``,
``probe.points=401``). ``--out`` (default: the config's ``output``, ``runs/analyze``)
receives ``analysis.json``, ``analysis.md``, ``force.png`` and, with the evaluation,
``evaluation.png``; ``--json`` / ``--plot`` put the JSON / force figure elsewhere. The
output paths are checked before any computation. The markdown report is printed. Exit
status 0; 2 for a bad config, an output path that cannot be written (the message names
it) or a spec that cannot be loaded (the message names the spec).

From Python, :func:`run` does what the CLI does (analysis, then the files) without the
argument parsing and printing; :func:`analyze` only computes the results.

Modules
-------
===========================  ===============================================================
:mod:`agents.analyze`        this overview, the CLI (:func:`main`), :func:`run` and
                             :func:`analyze`; re-exports the public names of the others
:mod:`agents.analyze.config` :class:`AnalyzeConfig` and its sections, :func:`load_config`,
                             :func:`load` (a controller, errors naming the spec)
:mod:`agents.analyze.shape`  the probe of ``f(v)``, feature sensitivity, the fits and
                             AIC/BIC, the shape numbers and the marginality index
                             (**Definitions**)
:mod:`agents.analyze.eval`   the evaluation at unseen sizes: plan, episode jobs,
                             aggregation (**Evaluation**)
:mod:`agents.analyze.report` ``analysis.json`` (**JSON**: every key), ``analysis.md``, the
                             figures, the output-path check
===========================  ===============================================================

Example:
    >>> from agents.policies import load_policy
    >>> res = analyze_shape(load_policy("baseline:linear:g=0.01"), AnalyzeConfig())
    >>> res["best_model"], round(res["slope_at_v0"], 6), round(res["marginality_index"], 6)
    ('linear', -0.02, 0.0)
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.analyze.config import (
    DEFAULT_CONFIG,
    ROOT,
    AnalyzeConfig,
    ConfigError,
    EvalSpec,
    PlotSpec,
    ProbeSpec,
    TypicalSpec,
    load,
    load_config,
    policy_env,
)
from agents.analyze.eval import (
    OBS_ONLY_KEYS,
    aggregate_runs,
    episode_job,
    evaluate,
    plan_evaluation,
    snapshot_job,
)
from agents.analyze.report import (
    FORMAT,
    check_output_paths,
    markdown_report,
    plot_evaluation,
    plot_forces,
    write_json,
)
from agents.analyze.shape import (
    MODELS,
    TYPICAL_QUANTILES,
    _weights,  # noqa: F401 - re-exported (tests)
    analyze_controller,
    analyze_shape,
    feature_sensitivity,
    fit_family,
    marginal_shape,
    probe_observations,
    typical_env_config,
    typical_observations,
)
from flockenv.io import json_safe, write_atomic

#: The former private JSON helper, now :func:`flockenv.io.json_safe`.
_jsonable = json_safe


def analyze(
    specs: Sequence[str],
    cfg: AnalyzeConfig | None = None,
    evaluate_flock: bool = True,
    progress: bool = False,
) -> list[dict[str, Any]]:
    """Analyse several controllers (shape, then optionally the evaluation).

    Args:
        specs: controller specs (module docstring).
        cfg: the config (default: :class:`AnalyzeConfig` defaults).
        evaluate_flock: run the evaluation on the paper's axes.
        progress: progress bars on stderr.

    Returns:
        One JSON-ready object per controller (keys: :mod:`agents.analyze.report`).

    Raises:
        ValueError: a spec cannot be loaded (the message names it).
    """
    cfg = cfg or AnalyzeConfig()
    policies = [load(str(s), v0=cfg.v0) for s in specs]
    results = [analyze_shape(p, cfg, typical_observations(p, cfg)) for p in policies]
    if evaluate_flock:
        for r, ev in zip(results, evaluate(cfg, policies, progress=progress), strict=True):
            r["evaluation"] = ev
    return [json_safe(r) for r in results]


@dataclass(frozen=True)
class AnalysisRun:
    """What :func:`run` computed and wrote.

    Attributes:
        results: one JSON-ready object per controller (as :func:`analyze` returns).
        paths: the files written, in this order: ``"json"``, ``"force_plot"``,
            ``"evaluation_plot"`` (with the evaluation), ``"report"``.
        report: the markdown report (the text of ``paths["report"]``).
        wall_s: seconds of the analysis itself (writing the files excluded).
    """

    results: list[dict[str, Any]]
    paths: dict[str, Path]
    report: str
    wall_s: float


def run(
    specs: Sequence[str],
    cfg: AnalyzeConfig | None = None,
    out: str | Path | None = None,
    json_path: str | Path | None = None,
    plot_path: str | Path | None = None,
    evaluate_flock: bool = True,
    progress: bool = False,
) -> AnalysisRun:
    """The whole ``flockenv analyze`` run: analyse ``specs``, then write every output file.

    Args:
        specs: controller specs (module docstring).
        cfg: the config (default: :class:`AnalyzeConfig` defaults).
        out: output folder (default ``cfg.output``): ``analysis.json``, ``force.png``,
            ``evaluation.png`` and ``analysis.md``.
        json_path: the JSON elsewhere (default ``out / "analysis.json"``).
        plot_path: the force figure elsewhere (default ``out / "force.png"``).
        evaluate_flock: run the evaluation (``False``: ``--no-eval``).
        progress: progress bars on stderr.

    Returns:
        The results, the written paths, the markdown report and the wall time.

    Raises:
        ConfigError: an output path cannot be written (checked before any computation;
            the message names the path).
        ValueError: a spec cannot be loaded (the message names it).
    """
    cfg = cfg or AnalyzeConfig()
    out = Path(out or cfg.output)
    paths = {
        "json": Path(json_path) if json_path else out / "analysis.json",
        "force_plot": Path(plot_path) if plot_path else out / "force.png",
    }
    if evaluate_flock:
        paths["evaluation_plot"] = out / "evaluation.png"
    paths["report"] = out / "analysis.md"
    names = {
        "json": "JSON output",
        "force_plot": "force plot",
        "evaluation_plot": "evaluation plot",
        "report": "report",
    }
    check_output_paths({names[k]: p for k, p in paths.items()}, folder=out)

    t0 = time.perf_counter()
    results = analyze(specs, cfg, evaluate_flock=evaluate_flock, progress=progress)
    wall = time.perf_counter() - t0

    out.mkdir(parents=True, exist_ok=True)
    write_json(results, cfg, paths["json"], wall)
    plot_forces(results, cfg, paths["force_plot"])
    if evaluate_flock and plot_evaluation(results, cfg, paths["evaluation_plot"]) is None:
        del paths["evaluation_plot"]  # nothing evaluated (not expected)
    report = markdown_report(results, cfg, wall)
    write_atomic(paths["report"], report)
    return AnalysisRun(results=results, paths=paths, report=report, wall_s=wall)


#: The default config as the docs name it (:func:`~flockenv.config.resolve_config`).
DEFAULT_CONFIG_NAME = "configs/analyze/default.yaml"


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``flockenv analyze``."""
    from flockenv.config import add_deprecated_aliases

    parser = argparse.ArgumentParser(
        prog="flockenv analyze",
        description="Is a speed controller marginal? Probe, classify and evaluate its force law.",
    )
    parser.add_argument(
        "specs",
        nargs="+",
        help="controllers: PPO run dir / model.zip, law .json, baseline:linear:g=0.01, ... "
        "(key=value items are config overrides)",
    )
    parser.add_argument(
        "--config",
        default=DEFAULT_CONFIG_NAME,
        help=f"analysis YAML (default {DEFAULT_CONFIG_NAME})",
    )
    parser.add_argument("--json", help="JSON output path (default OUT/analysis.json)")
    parser.add_argument("--plot", help="force-law figure path (default OUT/force.png)")
    parser.add_argument("--out", help="output folder (default: the config's output)")
    parser.add_argument("--no-eval", action="store_true", help="shape analysis only")
    parser.add_argument("--quiet", action="store_true", help="no progress bars or report")
    add_deprecated_aliases(parser)  # --output
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``flockenv analyze SPEC [SPEC ...] [options]``; returns the exit status."""
    from flockenv.config import resolve_config

    args = build_parser().parse_intermixed_args(argv)
    # key=value items are overrides unless they name a baseline or an existing path.
    is_override = [
        "=" in s and not s.startswith("baseline:") and not Path(s).exists() for s in args.specs
    ]
    specs = [s for s, o in zip(args.specs, is_override, strict=True) if not o]
    overrides = [s for s, o in zip(args.specs, is_override, strict=True) if o]
    if not specs:
        print("flockenv analyze: give at least one controller spec", file=sys.stderr)
        return 2
    try:
        cfg = load_config(resolve_config(args.config), overrides)
    except (ConfigError, OSError) as exc:
        print(f"flockenv analyze: configuration error: {exc}", file=sys.stderr)
        return 2
    try:
        res = run(
            specs,
            cfg,
            out=args.out,
            json_path=args.json,
            plot_path=args.plot,
            evaluate_flock=not args.no_eval,
            progress=not args.quiet,
        )
    except ConfigError as exc:  # e.g. an output path (checked before the analysis)
        print(f"flockenv analyze: configuration error: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"flockenv analyze: {exc}", file=sys.stderr)
        return 2
    if not args.quiet:
        print(res.report.rstrip())
        print(f"\nwrote {', '.join(str(p) for p in res.paths.values())}")
    return 0


__all__ = [
    "DEFAULT_CONFIG",
    "DEFAULT_CONFIG_NAME",
    "FORMAT",
    "MODELS",
    "OBS_ONLY_KEYS",
    "ROOT",
    "TYPICAL_QUANTILES",
    "AnalysisRun",
    "AnalyzeConfig",
    "ConfigError",
    "EvalSpec",
    "PlotSpec",
    "ProbeSpec",
    "TypicalSpec",
    "aggregate_runs",
    "analyze",
    "analyze_controller",
    "analyze_shape",
    "check_output_paths",
    "episode_job",
    "evaluate",
    "feature_sensitivity",
    "fit_family",
    "load",
    "load_config",
    "main",
    "marginal_shape",
    "markdown_report",
    "plan_evaluation",
    "plot_evaluation",
    "plot_forces",
    "policy_env",
    "probe_observations",
    "run",
    "snapshot_job",
    "typical_env_config",
    "typical_observations",
    "write_json",
]
