r"""CMA-ES search of a parametric speed-control law on the flock env's reward.

``flockenv search-law configs/search/default.yaml`` (or ``python -m agents.search``)
optimises the parameters of one law family of :mod:`agents.laws` by CMA-ES (package
``cma``, ask/tell) on the env's default reward, over whole episodes and several flock
sizes, candidates evaluated in parallel processes.

The search is split by reason to change; this module is its command line and
re-exports the public names (``from agents.search import X`` works for all):

============================  ========================================================
:mod:`agents.search.config`  the config (:class:`SearchConfig`, :func:`load_config`,
                             every key), the episodes of a generation
                             (:func:`episode_plan`, common random numbers) and the
                             :func:`objective`
:mod:`agents.search.eval`    running episodes of many policies in one
                             :class:`flockenv.parallel.JobPool` (:class:`Evaluator`)
:mod:`agents.search.cma`     the CMA-ES state, one generation, the incumbent,
                             checkpoint/resume, the final re-evaluation,
                             :func:`run_search`
:mod:`agents.search.report`  the output files (history, laws, ``summary.json``) and
                             the text report
============================  ========================================================

What is optimised
-----------------
Each bird applies the scalar force ``f(|v_i|)`` along its own velocity (the env's
action), a function of its own speed only (``u = |v_i| / v0_i``):

==========  ===========================================================  ==============
family      force (``u = |v| / v0``)                                     search vector
==========  ===========================================================  ==============
``poly``    ``f = sum_{k=1..K} c_k |v| (v0^2 - |v|^2)^k / v0^(2k)``      ``c_1 .. c_K``
``mlp``     ``f = v0 * scale * (W2 . tanh(W1 (u - 1) + b1) + b2)``       ``W1, b1, W2,
                                                                          b2``
==========  ===========================================================  ==============

(``K = degree``, ``H = hidden`` units.) ``poly`` contains the paper's laws:
``c_1 = g`` is the quartic law (near ``v0`` the linear law ``2 g (v0 - |v|)``),
``c_3 = 8 lam`` the marginal law (eq. 11; ``c_3 = 0.8`` for ``lam = 0.1``), so the
search can tell which of them the reward prefers. ``mlp`` (``3 H + 1`` numbers)
presupposes no shape.

**Parametrisation.** The search runs in the raw parameters (the coefficients ``c_k``,
or the network weights, the output scaled by ``scale``), from ``cma.x0`` (default: the
zero vector, *no control*) with step size ``cma.sigma0`` (default 0.5 for both
families). The paper's coefficients span orders of magnitude (linear ``g ~ 1e-3 .. 1``,
marginal ``c_3 ~ 0.8``), but on the default task the objective moves by ~0.05 from no
control to ``c_1 = 0.03`` and by only ~0.01 between ``c_1 = 0.03`` and ``1`` (or
``c_3 = 0.8`` and ``3``): the relevant region is coefficients of order 0.03 - 3, which
one isotropic step of 0.5 from zero reaches; CMA-ES then adapts the covariance
(per-coordinate scales and correlations, e.g. between ``c_1`` and ``c_3``). ``cma.stds``
(per-coordinate multipliers of ``sigma0``) and ``cma.bound`` (a box ``[-b, b]``) are
optional. Candidates with ``c_1 < 0`` destabilise the speed (it collapses to 0 or runs
away): they score badly and steer the search, no special handling needed.

The objective, the common random numbers and the config keys are documented in
:mod:`agents.search.config`; the incumbent, determinism and resume in
:mod:`agents.search.cma`; the outputs in :mod:`agents.search.report`.

CLI
---
::

    flockenv search-law CONFIG [key=value ...] [--out DIR] [--workers N] [--quiet] [--restart]
    python -m agents.search configs/search/smoke.yaml output=/tmp/s

Cost (measured on the 2-core development machine, one numba thread per worker,
``substeps = 10``, 500-step episodes): an episode costs 0.074 s (N = 27), 0.114 s
(N = 64) and 0.284 s (N = 216) on an idle core; ``benchmarks/bench_law_search.py``
on the default config gave 6.6 episodes/s with 1 worker and 10.6 with 2 (1.6x, with
another job holding most of one core; 1.0x when it held both). A generation of
``default.yaml`` as it was then (sizes 3, 4, 6; 10 candidates + the incumbent, 3 sizes
x 3 episodes = 99 episodes, ~15.6 s of CPU) then takes ~9 s, its 100 generations
~13 - 16 min, plus ~25 s of final
re-evaluation (288 episodes) and, on the first run only, ~25 s of warm-start snapshots
(24 thermalisations). ``mlp.yaml`` (12 + 1 candidates x 6 episodes, 80 generations):
~8 - 10 min. Measured with 1 worker on a busy machine: 20.7 s per default generation
(25 generations in 8.6 min).

What it found (``default.yaml`` cut to 25 generations, ``final_seeds_per_size: 8``):
``c = [0.073, 0.151, 0.861, 0.133]``, a marginal-like ``c_3 ~ 8 x 0.11`` with a weak
linear part; on 24 fresh common episodes it tied the linear law ``g = 0.1``
(+0.0002 +- 0.0006), beat the marginal law ``lam = 0.1`` (+0.0039 +- 0.0013), linear
``g = 0.01`` (+0.019 +- 0.005) and no control (+0.042 +- 0.010). At these sizes
(``L <= 6``) the reward separates weak from adequate control, not linear from marginal.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from agents.search.cma import (
    CHECKPOINT_FORMAT,
    RESUMABLE_KEYS,
    final_evaluation,
    global_numpy_state,
    load_checkpoint,
    new_state,
    run_generation,
    run_search,
    save_checkpoint,
)
from agents.search.config import (
    BAD_OBJECTIVE,
    DEFAULT_CONFIG,
    DEFAULT_ENV,
    DEFAULT_REFERENCES,
    CMASpec,
    SearchConfig,
    episode_plan,
    load_config,
    objective,
    objective_se,
)
from agents.search.eval import Evaluator, evaluate_candidates, law_policy
from agents.search.report import HISTORY_FIELDS, OUTPUT_FILES, format_report
from flockenv.config import ConfigError, add_deprecated_aliases, resolve_config
from flockenv.io import check_writable_dir

#: The default config as the docs name it (:func:`~flockenv.config.resolve_config`).
DEFAULT_CONFIG_NAME = "configs/search/default.yaml"


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``flockenv search-law``."""
    parser = argparse.ArgumentParser(
        prog="flockenv search-law",
        description="CMA-ES search of a parametric speed-control law (agents/search/).",
    )
    parser.add_argument(
        "config",
        nargs="?",
        default=DEFAULT_CONFIG_NAME,
        help=f"search YAML (default: {DEFAULT_CONFIG_NAME})",
    )
    parser.add_argument(
        "overrides", nargs="*", help="key=value overrides, dotted for sections (cma.popsize=8)"
    )
    parser.add_argument("--out", help="output folder (overrides `output`)")
    parser.add_argument("--workers", type=int, help="worker processes (overrides `workers`)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument(
        "--restart", action="store_true", help="discard an earlier run in the output folder"
    )
    add_deprecated_aliases(parser)  # --output, --no-resume
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``flockenv search-law [CONFIG] [key=value ...]``; returns the exit status."""
    args = build_parser().parse_intermixed_args(argv)
    if args.config is not None and "=" in args.config and not Path(args.config).exists():
        args.overrides.insert(0, args.config)
        args.config = DEFAULT_CONFIG_NAME
    try:
        overrides = list(args.overrides)
        if args.out:
            overrides.append(f"output={args.out}")
        if args.workers is not None:
            overrides.append(f"workers={args.workers}")
        cfg = load_config(resolve_config(args.config), overrides)
        check_writable_dir(cfg.output, "output (the search folder)")
        summary = run_search(cfg, progress=not args.quiet, restart=args.restart)
    except (ConfigError, OSError) as exc:
        print(f"flockenv search-law: configuration error: {exc}", file=sys.stderr)
        return 2
    if summary.get("new_generations") == 0 and not args.quiet:
        print("search-law: already finished (rerun with --restart or more cma.generations)")
    print(format_report(summary, Path(cfg.output)))
    return 0


__all__ = [
    "BAD_OBJECTIVE",
    "CHECKPOINT_FORMAT",
    "DEFAULT_CONFIG",
    "DEFAULT_CONFIG_NAME",
    "DEFAULT_ENV",
    "DEFAULT_REFERENCES",
    "HISTORY_FIELDS",
    "OUTPUT_FILES",
    "RESUMABLE_KEYS",
    "CMASpec",
    "Evaluator",
    "SearchConfig",
    "episode_plan",
    "evaluate_candidates",
    "final_evaluation",
    "format_report",
    "global_numpy_state",
    "law_policy",
    "load_checkpoint",
    "load_config",
    "main",
    "new_state",
    "objective",
    "objective_se",
    "run_generation",
    "run_search",
    "save_checkpoint",
]
