r"""CMA-ES search of a parametric speed-control law on the flock env's reward.

``flockenv search-law configs/search/default.yaml`` (or ``python -m agents.search_law``)
optimises the parameters of one law family of :mod:`agents.laws` by CMA-ES (package
``cma``, ask/tell) on the env's default reward, over whole episodes and several flock
sizes, candidates evaluated in parallel processes.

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

Objective
---------
The objective of a candidate is the mean over ``sizes`` of the mean over its
``seeds_per_size`` episodes of :func:`agents.rollout.run_episode`\ ``(...)["reward"]``,
the episode mean of the env's per-step reward
``w_corr xi / L - w_drift ((s - v0) / v0)^2`` (CMA-ES minimises its negative). An
episode that terminates on a numerical instability just gets the env's penalised
reward (``unstable_penalty``); a non-finite objective is replaced by
:data:`BAD_OBJECTIVE`. The env is ``configs/train/default.yaml``'s (the one PPO trains
on, so both learners face the same task) with ``features: []`` (a law reads only the
speed columns): ``T = 0.01``, ``substeps = 10``, ``a_max = 0.5``, ``max_cycles = 500``
(50 time units),
``xi`` every 10 steps, resets from a pool of ``n_snapshots = 8`` states thermalised for
100 time units under the marginal law (``lam = 0.1``); ``L``/``box`` come from ``sizes``.

**Common random numbers.** Every candidate of a generation is evaluated on the same
episodes -- the same ``(size, reset seed, snapshot_index)`` list, drawn from
``SeedSequence([seed, 1, generation])`` (snapshot indices stratified: consecutive
from a random offset) -- so candidates are ranked on the same noise (the physics is
deterministic given the reset seed); each generation draws new episodes, so the search
does not overfit one set. The final re-evaluation uses ``SeedSequence([seed, 2])``
and ``final_seeds_per_size`` episodes per size, again shared by every law it scores.

**The best law (incumbent).** Episodes differ between generations, so objectives of
different generations are not comparable (an easy set of episodes lifts every
candidate). The best law so far is therefore re-run in every generation on that
generation's episodes, beside the ``popsize`` candidates (one extra policy per
generation, not told to CMA-ES), and a candidate replaces it only by beating it on
those same episodes. The incumbent's objectives in the generations after the one it
won are kept (``objective_later_mean``: an estimate free of the selection bias).

Determinism: CMA-ES samples from its own ``numpy.random.RandomState(seed)`` (option
``randn``; the global NumPy generator is also isolated around every CMA call), episode
rewards are gathered by index, not completion order, so the same config gives the same
history with 1 or 2 workers, and resuming gives the same result as not stopping.

Config keys (``configs/search/*.yaml``; unknown keys raise ``ConfigError``)
--------------------------------------------------------------------------
=========================  =====================================================
key                        meaning (default)
=========================  =====================================================
``family``                 ``"poly"`` or ``"mlp"`` (``"poly"``)
``degree``                 K of ``poly`` (4)
``hidden``, ``scale``      H and output scale of ``mlp`` (8, 0.1)
``seed``                   seed of CMA-ES and of the episodes (0)
``sizes``                  flock sizes: ``L`` (cube) or ``[L1, L2, L3]`` ([3, 4, 6])
``seeds_per_size``         episodes per size per candidate (3)
``env``                    env overrides (``FlockEnvConfig`` keys except ``L``/``box``)
``cma.generations``        generations (100)
``cma.popsize``            candidates per generation (10)
``cma.sigma0``             initial step size (0.5)
``cma.x0``                 start vector (``null``: zeros, no control)
``cma.stds``               per-coordinate multipliers of ``sigma0`` (``null``)
``cma.bound``              box ``[-bound, bound]`` on every parameter (``null``)
``cma.options``            further ``cma`` options (``{}``)
``final_seeds_per_size``   episodes per size of the final re-evaluation (16; 0: none)
``references``             policies re-evaluated with the result (zero, marginal
                           ``lam = 0.1``, linear ``g = 0.1`` and ``0.01``)
``workers``                processes (2; the machine has 2 cores)
``threads_per_worker``     numba threads per process (1)
``output``                 output folder (``runs/search/default``)
``checkpoint_every``       generations between checkpoints (1)
=========================  =====================================================

Overrides: ``key=value``, dotted for sections (``env.T=0.02``, ``cma.popsize=8``).

Outputs (in ``output``)
-----------------------
* ``best_law.json``: the incumbent (:func:`agents.laws.save_law`; loadable by
  :func:`agents.laws.load_law` and :func:`agents.policies.load_policy`), ``meta``:
  config, ``generation`` (when it became best), ``objective`` (on that generation's
  episodes) and ``objective_se`` (its episode-noise standard error),
  ``objective_later_mean`` / ``objective_later_generations``, ``evaluations``,
  ``episodes``, ``code_version`` (``git rev-parse HEAD``, ``+dirty`` if modified, else
  the package version) and, at the end, ``final_objective`` / ``final_objective_se``;
* ``mean_law.json``: the final CMA-ES mean (the search distribution's centre, less
  biased by selection noise than the best candidate);
* ``history.csv`` / ``history.jsonl``: one row per generation: ``gen``, ``evals``
  (candidates so far), ``episodes`` (so far, incumbent included), ``best_objective``
  (the best law so far, on this generation's episodes), ``best_generation``,
  ``gen_best, gen_mean, gen_std`` (over the candidates), ``sigma``, ``n_terminated``
  (unstable episodes), ``wall_s`` (cumulative), ``busy_s`` (CPU seconds in episodes),
  ``best_params``, ``mean_params`` (the CMA-ES mean);
* ``summary.json``: the final re-evaluation of ``best``, ``cma_mean`` and the
  ``references`` on common fresh episodes (objective, standard error, per-size means,
  paired difference to ``best`` with its standard error), the ranking, stop reason,
  budget and wall times;
* ``checkpoint.pkl``: the pickled CMA-ES state, history, best and RNG states, written
  atomically every ``checkpoint_every`` generations.

Resume
------
Rerunning the same command resumes from ``checkpoint.pkl``: a run killed (even by
SIGKILL) loses at most the generations since the last checkpoint (with the default
``checkpoint_every: 1``, only the one in progress), and the resumed run ends exactly
where an uninterrupted one would. ``cma.generations`` may be raised to continue a
finished run; ``workers``, ``threads_per_worker``, ``output``, ``checkpoint_every``,
``final_seeds_per_size``, ``references`` and ``env.snapshot_dir`` may change too. Any
other difference from the checkpoint's config raises ``ConfigError`` naming the keys
(``--restart`` discards the old outputs instead). A finished run (its generations
done, or CMA-ES stopped, and ``summary.json`` written) returns at once; delete
``summary.json`` to redo only the final re-evaluation (e.g. with other ``references``).

CLI
---
::

    flockenv search-law CONFIG [key=value ...] [--out DIR] [--workers N] [--quiet] [--restart]
    python -m agents.search_law configs/search/smoke.yaml output=/tmp/s

Cost (measured on the 2-core development machine, one numba thread per worker,
``substeps = 10``, 500-step episodes): an episode costs 0.074 s (N = 27), 0.114 s
(N = 64) and 0.284 s (N = 216) on an idle core; ``benchmarks/bench_law_search.py``
on the default config gave 6.6 episodes/s with 1 worker and 10.6 with 2 (1.6x, with
another job holding most of one core; 1.0x when it held both). A generation of
``default.yaml`` (10 candidates + the incumbent, 3 sizes x 3 episodes = 99 episodes,
~15.6 s of CPU) then takes ~9 s, its 100 generations ~13 - 16 min, plus ~25 s of final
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
import contextlib
import csv
import dataclasses
import json
import math
import os
import pickle
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.laws import FAMILIES, MLPLaw, SpeedLaw, make_law, save_law
from baselines.evaluate import SizeSpec
from flockenv.env.config import FlockEnvConfig
from flockenv.parallel import set_numba_threads, spawn_pool
from flockenv.sim import ConfigError
from flockenv.sim.config import (
    apply_overrides,
    dataclass_from_dict,
    load_yaml_mapping,
)

REPO = Path(__file__).resolve().parents[1]
DEFAULT_CONFIG = REPO / "configs" / "search" / "default.yaml"

#: Objective given to a candidate whose objective is not finite (rewards are O(0.1)).
BAD_OBJECTIVE = -100.0
#: ``SeedSequence`` streams of the episode plans (``[seed, stream, generation]``).
GEN_STREAM, FINAL_STREAM = 1, 2
CHECKPOINT_FORMAT = 1

#: The PPO training env of ``configs/train/default.yaml`` without observation features.
DEFAULT_ENV: dict[str, Any] = {
    "T": 0.01,
    "dt": 0.01,
    "substeps": 10,
    "max_cycles": 500,
    "corr_every": 10,
    "features": [],
    "warm_start": "marginal",
    "warm_start_lam": 0.1,
    "warm_start_time": 100.0,
    "n_snapshots": 8,
    "a_max": 0.5,
}
DEFAULT_REFERENCES = (
    "baseline:zero",
    "baseline:marginal:lam=0.1",
    "baseline:linear:g=0.1",
    "baseline:linear:g=0.01",
)
#: Keys whose change does not change the search (allowed when resuming).
RESUMABLE_KEYS = (
    "workers",
    "threads_per_worker",
    "output",
    "checkpoint_every",
    "final_seeds_per_size",
    "references",
    "cma.generations",
    "env.snapshot_dir",
)
#: cma options the search sets itself.
_RESERVED_CMA = ("popsize", "seed", "randn", "bounds", "CMA_stds", "maxiter", "maxfevals")


def _is_int(v: Any) -> bool:
    return isinstance(v, int | np.integer) and not isinstance(v, bool)


def _is_num(v: Any) -> bool:
    return isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool)


def _float_tuple(name: str, v: Any) -> tuple[float, ...] | None:
    if v is None:
        return None
    if isinstance(v, str | Mapping) or not isinstance(v, Sequence):
        raise ConfigError(f"{name}={v!r}: must be a list of numbers")
    if not all(_is_num(x) and math.isfinite(float(x)) for x in v):
        raise ConfigError(f"{name}={list(v)!r}: must be finite numbers")
    return tuple(float(x) for x in v)


# --------------------------------------------------------------------------- config
@dataclass(frozen=True)
class CMASpec:
    """CMA-ES settings (the ``cma:`` section).

    Attributes:
        generations: generations to run (the budget is ``generations * popsize``
            candidates).
        popsize: candidates per generation (``>= 2``).
        sigma0: initial step size, in parameter units.
        x0: start vector (``None``: zeros, i.e. no speed control).
        stds: optional per-coordinate multipliers of ``sigma0`` (``CMA_stds``).
        bound: optional box ``[-bound, bound]`` on every parameter.
        options: further options passed to :class:`cma.CMAEvolutionStrategy`.
    """

    generations: int = 70
    popsize: int = 10
    sigma0: float = 0.5
    x0: tuple[float, ...] | None = None
    stds: tuple[float, ...] | None = None
    bound: float | None = None
    options: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not _is_int(self.generations) or self.generations < 1:
            raise ConfigError(f"cma.generations={self.generations!r}: must be an integer >= 1")
        if not _is_int(self.popsize) or self.popsize < 2:
            raise ConfigError(f"cma.popsize={self.popsize!r}: must be an integer >= 2")
        if not _is_num(self.sigma0) or not math.isfinite(self.sigma0) or self.sigma0 <= 0:
            raise ConfigError(f"cma.sigma0={self.sigma0!r}: must be a finite number > 0")
        object.__setattr__(self, "x0", _float_tuple("cma.x0", self.x0))
        object.__setattr__(self, "stds", _float_tuple("cma.stds", self.stds))
        if self.stds is not None and min(self.stds) <= 0:
            raise ConfigError(f"cma.stds={list(self.stds)!r}: must be > 0")
        if self.bound is not None and (
            not _is_num(self.bound) or not math.isfinite(self.bound) or self.bound <= 0
        ):
            raise ConfigError(f"cma.bound={self.bound!r}: must be a finite number > 0 or null")
        if not isinstance(self.options, Mapping):
            raise ConfigError(f"cma.options={self.options!r}: must be a mapping")
        reserved = sorted(set(self.options) & set(_RESERVED_CMA))
        if reserved:
            raise ConfigError(f"cma.options: {reserved} are set by the search itself")
        object.__setattr__(self, "options", dict(self.options))


@dataclass(frozen=True)
class SearchConfig:
    """A law search (see the module docstring for every key).

    Attributes:
        family: ``"poly"`` or ``"mlp"``.
        degree: ``K`` of the polynomial family.
        hidden: hidden units of the MLP family.
        scale: output scale of the MLP family (1/time).
        seed: seed of CMA-ES and of the episode plans.
        sizes: training flock sizes (:class:`baselines.evaluate.SizeSpec`).
        seeds_per_size: episodes per size per candidate.
        env: env overrides (:class:`~flockenv.env.config.FlockEnvConfig` keys; ``L`` and
            ``box`` are set per size).
        cma: CMA-ES settings.
        final_seeds_per_size: episodes per size of the final re-evaluation (0: skip).
        references: policy specs (:func:`agents.policies.load_policy`: baselines or law
            files) re-evaluated with the result.
        workers: worker processes.
        threads_per_worker: numba threads per process.
        output: output folder.
        checkpoint_every: generations between checkpoints.
    """

    family: str = "poly"
    degree: int = 4
    hidden: int = 8
    scale: float = 0.1
    seed: int = 0
    sizes: tuple = (3, 4, (32, 4, 4))
    seeds_per_size: int = 2
    env: dict = field(default_factory=lambda: dict(DEFAULT_ENV))
    cma: CMASpec = CMASpec()
    final_seeds_per_size: int = 16
    references: tuple[str, ...] = DEFAULT_REFERENCES
    workers: int = 2
    threads_per_worker: int = 1
    output: str = "runs/search/default"
    checkpoint_every: int = 1

    def __post_init__(self) -> None:
        if self.family not in FAMILIES:
            raise ConfigError(f"family={self.family!r}: must be one of {sorted(FAMILIES)}")
        for name in ("degree", "hidden", "seeds_per_size", "checkpoint_every"):
            v = getattr(self, name)
            if not _is_int(v) or v < 1:
                raise ConfigError(f"{name}={v!r}: must be an integer >= 1")
        if not _is_num(self.scale) or not math.isfinite(self.scale) or self.scale <= 0:
            raise ConfigError(f"scale={self.scale!r}: must be a finite number > 0")
        if not _is_int(self.seed) or self.seed < 0:
            raise ConfigError(f"seed={self.seed!r}: must be an integer >= 0")
        if not _is_int(self.final_seeds_per_size) or self.final_seeds_per_size < 0:
            raise ConfigError(
                f"final_seeds_per_size={self.final_seeds_per_size!r}: must be an integer >= 0"
            )
        if not _is_int(self.workers) or not 1 <= self.workers <= 64:
            raise ConfigError(f"workers={self.workers!r}: must be an integer in [1, 64]")
        if not _is_int(self.threads_per_worker) or self.threads_per_worker < 1:
            raise ConfigError(
                f"threads_per_worker={self.threads_per_worker!r}: must be an integer >= 1"
            )
        if not isinstance(self.output, str) or not self.output:
            raise ConfigError(f"output={self.output!r}: must be a folder path")
        # sizes
        if isinstance(self.sizes, str | int) or not self.sizes:
            raise ConfigError(f"sizes={self.sizes!r}: must be a non-empty list of sizes")
        sizes = tuple(s if isinstance(s, SizeSpec) else SizeSpec.parse(s) for s in self.sizes)
        if any(s.seeds is not None for s in sizes):
            raise ConfigError("sizes: per-size seeds are not used by the search (seeds_per_size)")
        labels = [s.label for s in sizes]
        if len(set(labels)) != len(labels):
            raise ConfigError(f"sizes={labels}: each size once")
        object.__setattr__(self, "sizes", sizes)
        # env
        if not isinstance(self.env, Mapping):
            raise ConfigError(f"env={self.env!r}: must be a mapping of env overrides")
        env = dict(self.env)
        for key in ("L", "box"):
            if key in env:
                raise ConfigError(f"env.{key}: set per size by `sizes`, not in env")
        object.__setattr__(self, "env", env)
        for size in sizes:
            self.env_config(size)  # raises ConfigError naming a bad env key
        # cma
        if isinstance(self.cma, Mapping):
            object.__setattr__(self, "cma", dataclass_from_dict(CMASpec, dict(self.cma)))
        n = self.n_params
        for name in ("x0", "stds"):
            v = getattr(self.cma, name)
            if v is not None and len(v) != n:
                raise ConfigError(
                    f"cma.{name}: {len(v)} numbers given, the {self.family} family has {n} "
                    "parameters"
                )
        if self.cma.bound is not None and np.any(np.abs(self.x0) > self.cma.bound):
            raise ConfigError(f"cma.x0 lies outside the box [-{self.cma.bound}, {self.cma.bound}]")
        # references
        if isinstance(self.references, str):
            raise ConfigError(f"references={self.references!r}: must be a list of policy specs")
        refs = tuple(self.references)
        for spec in refs:
            _check_reference(spec)
        object.__setattr__(self, "references", refs)

    # ------------------------------------------------------------------ derived
    @property
    def n_params(self) -> int:
        """Length of the search vector."""
        return self.degree if self.family == "poly" else MLPLaw.n_params(self.hidden)

    @property
    def x0(self) -> np.ndarray:
        """The start vector (``cma.x0`` or zeros)."""
        if self.cma.x0 is None:
            return np.zeros(self.n_params)
        return np.array(self.cma.x0, dtype=np.float64)

    @property
    def law_options(self) -> dict[str, Any]:
        """Keyword options of :func:`agents.laws.make_law` for this family."""
        return {"hidden": self.hidden, "scale": float(self.scale)} if self.family == "mlp" else {}

    def env_config(self, size: SizeSpec) -> FlockEnvConfig:
        """The env of one training size."""
        try:
            return FlockEnvConfig.from_dict({**self.env, **size.env_kwargs()})
        except ConfigError as exc:
            raise ConfigError(f"env ({size.label}): {exc}") from exc

    @property
    def v0(self) -> float:
        """Nominal reference speed of the env."""
        return float(self.env_config(self.sizes[0]).v0)

    def make_law(self, params: Sequence[float]) -> SpeedLaw:
        """The law of a search vector."""
        return make_law(self.family, params, v0=self.v0, **self.law_options)

    # ---------------------------------------------------------------- construction
    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SearchConfig:
        """Build from a mapping; unknown keys (also in ``cma``) raise :class:`ConfigError`."""
        data = dict(data)
        if "cma" in data:
            if not isinstance(data["cma"], Mapping | CMASpec):
                raise ConfigError(f"cma={data['cma']!r}: must be a mapping")
            if isinstance(data["cma"], Mapping):
                data["cma"] = dataclass_from_dict(CMASpec, dict(data["cma"]))
        if "env" in data and data["env"] is None:
            data["env"] = {}
        for key in ("sizes", "references"):
            if isinstance(data.get(key), list):
                data[key] = tuple(data[key])
        return dataclass_from_dict(cls, data)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data (JSON-serialisable) view; ``from_dict(to_dict())`` round-trips."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["sizes"] = [s.box[0] if len(set(s.box)) == 1 else list(s.box) for s in self.sizes]
        out["env"] = json.loads(json.dumps(self.env))
        out["references"] = list(self.references)
        c = dataclasses.asdict(self.cma)
        for key in ("x0", "stds"):
            if c[key] is not None:
                c[key] = list(c[key])
        out["cma"] = json.loads(json.dumps(c))
        return out

    def replace(self, **changes: Any) -> SearchConfig:
        """A validated copy with some top-level fields changed."""
        return SearchConfig.from_dict({**self.to_dict(), **changes})


def _check_reference(spec: Any) -> None:
    if not isinstance(spec, str):
        raise ConfigError(f"references: {spec!r}: must be a policy spec string")
    if spec.startswith("baseline:"):
        from agents.policies import parse_baseline
        from baselines.controllers import make_controller

        try:
            make_controller(parse_baseline(spec))
        except ValueError as exc:
            raise ConfigError(f"references: {exc}") from exc
    elif not spec.endswith(".json"):
        raise ConfigError(f"references: {spec!r}: must be baseline:NAME:... or a law .json file")


def load_config(
    path: str | Path | None = None, overrides: Sequence[str] | Mapping[str, Any] = ()
) -> SearchConfig:
    """Read a search YAML plus ``key=value`` overrides (dotted keys reach sections).

    Example overrides: ``workers=1``, ``cma.popsize=8``, ``env.T=0.02``, ``sizes=[3,4]``.
    """
    data = load_yaml_mapping(path) if path is not None else {}
    apply_overrides(data, overrides)
    return SearchConfig.from_dict(data)


# ------------------------------------------------------------------- episode plans
def episode_plan(
    cfg: SearchConfig, generation: int | None, per_size: int | None = None
) -> list[list[tuple[int, int | None]]]:
    """The shared episodes of one generation (``None``: of the final re-evaluation).

    Args:
        cfg: the search.
        generation: 0-based generation index, or ``None`` for the final re-evaluation.
        per_size: episodes per size (default ``seeds_per_size``, or
            ``final_seeds_per_size`` for the final re-evaluation).

    Returns:
        Per size (in ``cfg.sizes`` order), a list of ``(reset seed, snapshot_index)``
        (``snapshot_index`` is ``None`` without warm start).
    """
    if generation is None:
        entropy = [cfg.seed, FINAL_STREAM]
        n = cfg.final_seeds_per_size if per_size is None else per_size
    else:
        entropy = [cfg.seed, GEN_STREAM, int(generation)]
        n = cfg.seeds_per_size if per_size is None else per_size
    rng = np.random.default_rng(np.random.SeedSequence(entropy))
    plan = []
    for size in cfg.sizes:
        env = cfg.env_config(size)
        seeds = rng.integers(0, 2**31 - 1, size=n)
        offset = int(rng.integers(env.n_snapshots))
        snaps: list[int | None] = (
            [(offset + j) % env.n_snapshots for j in range(n)]
            if env.warm_start != "none"
            else [None] * n
        )
        plan.append([(int(s), k) for s, k in zip(seeds, snaps, strict=True)])
    return plan


def objective(rewards: Sequence[Sequence[float]]) -> float:
    """Mean over sizes of the mean over episodes (:data:`BAD_OBJECTIVE` if not finite).

    Args:
        rewards: per size, the episode rewards.
    """
    val = float(np.mean([np.mean(np.asarray(r, dtype=np.float64)) for r in rewards]))
    return val if math.isfinite(val) else BAD_OBJECTIVE


def objective_se(rewards: Sequence[Sequence[float]]) -> float:
    """Episode-noise standard error of :func:`objective` (sizes independent).

    ``nan`` with a single episode per size (no estimate); ``inf`` if not finite.
    """
    var = 0.0
    for r in rewards:
        r = np.asarray(r, dtype=np.float64)
        if len(r) < 2:
            return math.nan  # one episode per size: no noise estimate
        var += float(np.var(r, ddof=1)) / len(r)
    val = math.sqrt(var) / len(rewards)
    return val if math.isfinite(val) else math.inf


# --------------------------------------------------------------------------- workers
_WORKER: dict[str, Any] = {}


def _init_worker(env_dicts: Sequence[Mapping[str, Any]]) -> None:
    """Per-process setup: the env configs of the sizes (numba threads: set by the caller)."""
    _WORKER.clear()
    _WORKER["env_dicts"] = [dict(d) for d in env_dicts]
    _WORKER["envs"] = {}


def _env(size_index: int) -> Any:
    envs = _WORKER["envs"]
    if size_index not in envs:
        from flockenv.env.flock import FlockParallelEnv

        envs[size_index] = FlockParallelEnv(
            FlockEnvConfig.from_dict(_WORKER["env_dicts"][size_index])
        )
    return envs[size_index]


def _build_policy(policy: Mapping[str, Any], v0: float) -> Any:
    if "spec" in policy:
        from agents.policies import load_policy

        return load_policy(policy["spec"], v0=v0)
    return make_law(policy["family"], policy["params"], v0=v0, **policy.get("options", {}))


def _run_task(task: tuple) -> tuple:
    """Run one task: ``("episode", key, policy, size, seed, snap)`` or ``("snapshot", ...)``.

    Returns ``(key, reward, terminated, seconds)``.
    """
    from agents.rollout import run_episode

    t0 = time.perf_counter()
    kind, key = task[0], task[1]
    if kind == "snapshot":
        _env(task[2]).snapshot(task[3])
        return key, 0.0, False, time.perf_counter() - t0
    _, _, policy, size_index, seed, snap = task
    env = _env(size_index)
    options = {"snapshot_index": snap} if snap is not None else None
    rec = run_episode(_build_policy(policy, env.config.v0), env, seed=seed, options=options)
    return key, float(rec["reward"]), bool(rec["terminated"]), time.perf_counter() - t0


class Evaluator:
    """Runs episodes of policies on the sizes of a search, in a process pool or in-process.

    Use as a context manager (the pool lives for the whole search)::

        with Evaluator(cfg) as ev:
            ev.prepare_snapshots()
            rewards, terminated = ev.run(policies, episode_plan(cfg, 0))

    A policy is ``{"family": ..., "params": [...], "options": {...}}`` (a law of
    :mod:`agents.laws`) or ``{"spec": "baseline:zero"}`` (any
    :func:`agents.policies.load_policy` spec that needs no observation features).

    Args:
        cfg: the search.
        workers: processes (default ``cfg.workers``); 1 runs in this process.
    """

    def __init__(self, cfg: SearchConfig, workers: int | None = None) -> None:
        self.cfg = cfg
        self.workers = int(cfg.workers if workers is None else workers)
        self.env_dicts = [cfg.env_config(s).to_dict() for s in cfg.sizes]
        self._pool: Any = None
        self._threads_before: int | None = None
        self.episodes = 0
        #: Seconds spent inside episodes (all workers), for cost accounting.
        self.busy_s = 0.0

    def __enter__(self) -> Evaluator:
        threads = self.cfg.threads_per_worker
        if self.workers == 1:
            self._threads_before = set_numba_threads(threads)
            _init_worker(self.env_dicts)
            return self
        self._pool = spawn_pool(
            self.workers, threads, initializer=_init_worker, initargs=(self.env_dicts,)
        )
        return self

    def __exit__(self, exc_type: Any, *exc: Any) -> None:
        if self._pool is not None:
            if exc_type is None:
                self._pool.close()
            else:
                self._pool.terminate()
            self._pool.join()
            self._pool = None
        else:
            _WORKER.clear()
        if self._threads_before is not None:
            set_numba_threads(self._threads_before)
            self._threads_before = None

    def _map(self, tasks: list[tuple]) -> Iterator[tuple]:
        if self._pool is None:
            if not _WORKER:
                raise RuntimeError("Evaluator: use it as a context manager (with Evaluator(...))")
            return map(_run_task, tasks)
        return self._pool.imap_unordered(_run_task, tasks, chunksize=1)

    def prepare_snapshots(self) -> None:
        """Compute (or read) every warm-start snapshot once, before any episode.

        Each ``(size, k)`` is one task (so no two workers ever compute the same file);
        the parent then reads them all through ``env.snapshot(k)``.
        """
        from flockenv.env.flock import FlockParallelEnv

        tasks = []
        for i, d in enumerate(self.env_dicts):
            if d["warm_start"] != "none":
                tasks += [("snapshot", (i, k), i, k) for k in range(int(d["n_snapshots"]))]
        if not tasks:
            return
        # Largest flocks first: better balance.
        tasks.sort(key=lambda t: -self.cfg.sizes[t[2]].N)
        for *_, busy in self._map(tasks):
            self.busy_s += busy
        for d in self.env_dicts:
            if d["warm_start"] != "none":
                env = FlockParallelEnv(FlockEnvConfig.from_dict(d))
                for k in range(int(d["n_snapshots"])):
                    env.snapshot(k)

    def run(
        self,
        policies: Sequence[Mapping[str, Any]],
        plan: Sequence[Sequence[tuple[int, int | None]]],
        callback: Any = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Every policy on every episode of ``plan`` (the same episodes for all).

        Args:
            policies: policy descriptions (class docstring).
            plan: per size, ``(reset seed, snapshot_index)`` (:func:`episode_plan`).
            callback: optional ``callback(done, total)`` after each episode.

        Returns:
            ``(rewards, terminated)``, arrays ``(n_policies, n_sizes, n_episodes)``
            indexed by the inputs' order (whatever the completion order).
        """
        n_eps = len(plan[0])
        if any(len(p) != n_eps for p in plan):
            raise ValueError("plan: every size needs the same number of episodes")
        shape = (len(policies), len(plan), n_eps)
        rewards = np.full(shape, np.nan)
        terminated = np.zeros(shape, dtype=bool)
        tasks = []
        for i, pol in enumerate(policies):
            pol = dict(pol)
            if "params" in pol:
                pol["params"] = [float(x) for x in pol["params"]]
            for s, eps in enumerate(plan):
                for e, (seed, snap) in enumerate(eps):
                    tasks.append(("episode", (i, s, e), pol, s, int(seed), snap))
        # Largest flocks first: better balance over the workers.
        tasks.sort(key=lambda t: -self.cfg.sizes[t[3]].N)
        for done, (key, rew, term, busy) in enumerate(self._map(tasks), 1):
            rewards[key] = rew
            terminated[key] = term
            self.busy_s += busy
            if callback is not None:
                callback(done, len(tasks))
        self.episodes += len(tasks)
        return rewards, terminated


def law_policy(cfg: SearchConfig, params: Sequence[float]) -> dict[str, Any]:
    """The :class:`Evaluator` description of the law with search vector ``params``."""
    return {
        "family": cfg.family,
        "params": [float(x) for x in params],
        "options": cfg.law_options,
    }


def evaluate_candidates(
    cfg: SearchConfig,
    candidates: Sequence[Sequence[float]],
    generation: int = 0,
    workers: int | None = None,
) -> list[float]:
    """Objectives of search vectors on the episodes of ``generation`` (a one-off pool).

    The search itself keeps one :class:`Evaluator` for all generations; this helper is
    for checks and tests.
    """
    with Evaluator(cfg, workers) as ev:
        ev.prepare_snapshots()
        rewards, _ = ev.run([law_policy(cfg, x) for x in candidates], episode_plan(cfg, generation))
    return [objective(r) for r in rewards]


# ----------------------------------------------------------------------------- CMA
@contextlib.contextmanager
def _np_global_state(holder: dict) -> Iterator[None]:
    """Run a block with NumPy's global generator set to ``holder["np_state"]`` (and save it)."""
    # cma draws from the legacy global generator unless told otherwise: isolate it.
    saved = np.random.get_state()  # noqa: NPY002
    np.random.set_state(holder["np_state"])  # noqa: NPY002
    try:
        yield
    finally:
        holder["np_state"] = np.random.get_state()  # noqa: NPY002
        np.random.set_state(saved)  # noqa: NPY002


def _new_state(cfg: SearchConfig) -> dict[str, Any]:
    import cma

    holder: dict[str, Any] = {"np_state": np.random.RandomState(cfg.seed).get_state()}
    opts: dict[str, Any] = {
        "popsize": cfg.cma.popsize,
        "seed": np.nan,  # sampling uses our own generator (randn below)
        "randn": np.random.RandomState(cfg.seed).randn,
        "maxiter": np.inf,  # the generation budget is ours (it may grow on resume)
        "maxfevals": np.inf,
        "verbose": -9,
        "verb_disp": 0,
        "verb_log": 0,
        **cfg.cma.options,
    }
    if cfg.cma.bound is not None:
        opts["bounds"] = [-cfg.cma.bound, cfg.cma.bound]
    if cfg.cma.stds is not None:
        opts["CMA_stds"] = list(cfg.cma.stds)
    try:
        with _np_global_state(holder):
            es = cma.CMAEvolutionStrategy(cfg.x0.tolist(), cfg.cma.sigma0, opts)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"cma: {exc}") from exc
    return {
        "format": CHECKPOINT_FORMAT,
        "es": es,
        "np_state": holder["np_state"],
        "generation": 0,
        "evals": 0,
        "episodes": 0,
        "history": [],
        "best": None,
        "stop": None,
        "wall_s": 0.0,
    }


def _fingerprint(cfg: SearchConfig) -> dict[str, Any]:
    flat = _flatten(cfg.to_dict())
    return {k: v for k, v in flat.items() if k not in RESUMABLE_KEYS}


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping) and k in ("env", "cma"):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _json_safe(obj: Any) -> Any:
    """Replace non-finite floats by ``None`` (strict JSON), recursively."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_safe(v) for v in obj]
    return obj


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def code_version() -> str:
    """The git commit (``+dirty`` if modified) of the checkout, else the package version."""
    from flockenv.simulate import code_version as versions

    v = versions()
    return v.get("git", v["flockenv"])


# ---------------------------------------------------------------------------- search
HISTORY_FIELDS = (
    "gen",
    "evals",
    "episodes",
    "best_objective",
    "best_generation",
    "gen_best",
    "gen_mean",
    "gen_std",
    "sigma",
    "n_terminated",
    "wall_s",
    "busy_s",
    "best_params",
    "mean_params",
)
OUTPUT_FILES = (
    "checkpoint.pkl",
    "history.csv",
    "history.jsonl",
    "best_law.json",
    "mean_law.json",
    "summary.json",
)


def _write_history(out: Path, history: Sequence[Mapping[str, Any]]) -> None:
    buf = []
    for row in history:
        buf.append(json.dumps(_json_safe(row)))
    _write_atomic(out / "history.jsonl", ("\n".join(buf) + ("\n" if buf else "")).encode())
    tmp = out / "history.csv.tmp"
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(HISTORY_FIELDS))
        w.writeheader()
        for row in history:
            w.writerow(
                {
                    **row,
                    "best_params": json.dumps(row["best_params"]),
                    "mean_params": json.dumps(row["mean_params"]),
                }
            )
    os.replace(tmp, out / "history.csv")


def _best_meta(cfg: SearchConfig, state: Mapping[str, Any], version: str) -> dict[str, Any]:
    best = state["best"]
    return {
        "source": "flockenv search-law",
        "config": cfg.to_dict(),
        "generation": best["generation"],
        "objective": best["objective"],
        "objective_se": best["objective_se"],
        "objective_later_mean": (best["later_sum"] / best["later_n"] if best["later_n"] else None),
        "objective_later_generations": best["later_n"],
        "evaluations": state["evals"],
        "episodes": state["episodes"],
        "code_version": version,
    }


def _load_checkpoint(path: Path, cfg: SearchConfig) -> dict[str, Any]:
    with open(path, "rb") as fh:
        state = pickle.load(fh)
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise ConfigError(f"{path}: not a search checkpoint of format {CHECKPOINT_FORMAT}")
    old, new = state["fingerprint"], _fingerprint(cfg)
    diff = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
    if diff:
        detail = "; ".join(f"{k}: {old.get(k)!r} -> {new.get(k)!r}" for k in diff[:6])
        raise ConfigError(
            f"{path}: the checkpoint was written by a different search config ({detail}); "
            "rerun with --restart to discard it, or choose another output folder"
        )
    if state["generation"] > cfg.cma.generations and not state["stop"]:
        raise ConfigError(
            f"{path}: the checkpoint already has {state['generation']} generations, more "
            f"than cma.generations={cfg.cma.generations}; use --restart or "
            f"cma.generations>={state['generation']}"
        )
    return state


def _save_checkpoint(out: Path, cfg: SearchConfig, state: dict[str, Any]) -> None:
    state["fingerprint"] = _fingerprint(cfg)
    state["config"] = cfg.to_dict()
    _write_atomic(out / "checkpoint.pkl", pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL))


def _generation(cfg: SearchConfig, state: dict[str, Any], ev: Evaluator) -> bool:
    """One generation: ask, evaluate (with the incumbent), tell; returns "new best"."""
    gen = state["generation"]
    es = state["es"]
    with _np_global_state(state):
        xs = es.ask()
    policies = [law_policy(cfg, x) for x in xs]
    best = state["best"]
    if best is not None:  # the incumbent runs on the same episodes as the candidates
        policies.append(law_policy(cfg, best["params"]))
    busy0 = ev.busy_s
    rewards, terminated = ev.run(policies, episode_plan(cfg, gen))
    objs = [objective(r) for r in rewards]
    cand = objs[: len(xs)]
    with _np_global_state(state):
        es.tell(xs, [-f for f in cand])
        stop = {k: str(v) for k, v in dict(es.stop()).items()}
    i_best = int(np.argmax(cand))
    improved = best is None or cand[i_best] > objs[-1]
    if best is not None and not improved:
        best["later_sum"] += objs[-1]
        best["later_n"] += 1
    if improved:
        state["best"] = best = {
            "params": [float(v) for v in xs[i_best]],
            "objective": cand[i_best],
            "objective_se": objective_se(rewards[i_best]),
            "generation": gen + 1,
            "later_sum": 0.0,
            "later_n": 0,
        }
    state["generation"] = gen + 1
    state["stop"] = stop or None
    state["evals"] += len(xs)
    state["episodes"] += rewards.size
    state["history"].append(
        {
            "gen": gen + 1,
            "evals": state["evals"],
            "episodes": state["episodes"],
            "best_objective": cand[i_best] if improved else objs[-1],
            "best_generation": best["generation"],
            "gen_best": cand[i_best],
            "gen_mean": float(np.mean(cand)),
            "gen_std": float(np.std(cand)),
            "sigma": float(es.sigma),
            "n_terminated": int(terminated.sum()),
            "wall_s": 0.0,
            "busy_s": round(ev.busy_s - busy0, 3),
            "best_params": list(best["params"]),
            "mean_params": [float(v) for v in es.mean],
        }
    )
    return improved


def run_search(cfg: SearchConfig, progress: bool = True, restart: bool = False) -> dict[str, Any]:
    """Run (or resume, or just report) the search of ``cfg``; returns the summary.

    Args:
        cfg: the search.
        progress: show a progress bar (one tick per generation).
        restart: discard the outputs of an earlier run in ``cfg.output`` first.

    Returns:
        The content of ``summary.json`` plus ``"new_generations"`` (generations run by
        this call; 0 for a finished run).

    Raises:
        ConfigError: a checkpoint from a different config (see the module docstring).
    """
    from tqdm import tqdm

    out = Path(cfg.output)
    if restart:
        for name in OUTPUT_FILES:
            (out / name).unlink(missing_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    ckpt = out / "checkpoint.pkl"
    state = _load_checkpoint(ckpt, cfg) if ckpt.exists() else _new_state(cfg)
    summary_path = out / "summary.json"

    def finished() -> bool:
        return bool(state["stop"]) or state["generation"] >= cfg.cma.generations

    if finished() and summary_path.exists():
        summary = json.loads(summary_path.read_text())
        if summary.get("generations") == state["generation"]:
            summary["new_generations"] = 0
            return summary
    version = code_version()
    _write_history(out, state["history"])
    if state["best"] is not None:
        save_law(
            cfg.make_law(state["best"]["params"]),
            out / "best_law.json",
            _json_safe(_best_meta(cfg, state, version)),
        )
    new_gens = 0
    t_start = time.perf_counter()
    wall0 = state["wall_s"]
    with Evaluator(cfg) as ev:
        t = time.perf_counter()
        ev.prepare_snapshots()
        t_snap = time.perf_counter() - t
        bar = tqdm(
            total=cfg.cma.generations,
            initial=min(state["generation"], cfg.cma.generations),
            desc="search-law",
            unit="gen",
            disable=not progress,
            file=sys.stderr,
        )
        try:
            while not finished():
                improved = _generation(cfg, state, ev)
                state["wall_s"] = wall0 + time.perf_counter() - t_start
                state["history"][-1]["wall_s"] = round(state["wall_s"], 3)
                new_gens += 1
                if state["generation"] % cfg.checkpoint_every == 0 or finished():
                    _save_checkpoint(out, cfg, state)
                _write_history(out, state["history"])
                if improved:
                    save_law(
                        cfg.make_law(state["best"]["params"]),
                        out / "best_law.json",
                        _json_safe(_best_meta(cfg, state, version)),
                    )
                row = state["history"][-1]
                bar.set_postfix_str(
                    f"best {row['best_objective']:.4f} mean {row['gen_mean']:.4f} "
                    f"sigma {row['sigma']:.3g}"
                )
                bar.update(1)
        finally:
            bar.close()
        t_search = time.perf_counter() - t_start
        _save_checkpoint(out, cfg, state)
        summary = _final(cfg, state, ev, out, version)
    summary.update(
        {
            "snapshot_s": round(t_snap, 3),
            "this_call_s": round(time.perf_counter() - t_start, 3),
            "this_call_search_s": round(t_search, 3),
        }
    )
    summary = _json_safe(summary)
    _write_atomic(summary_path, (json.dumps(summary, indent=2) + "\n").encode())
    summary["new_generations"] = new_gens
    return summary


def _final(
    cfg: SearchConfig, state: dict[str, Any], ev: Evaluator, out: Path, version: str
) -> dict[str, Any]:
    """Final re-evaluation; writes ``best_law.json`` (with it) and ``mean_law.json``."""
    es = state["es"]
    mean = [float(v) for v in es.mean]
    meta = _best_meta(cfg, state, version)
    policies = {
        "best": law_policy(cfg, state["best"]["params"]),
        "cma_mean": law_policy(cfg, mean),
    }
    for spec in cfg.references:
        policies[spec] = {"spec": spec}
    final: dict[str, Any] | None = None
    t = time.perf_counter()
    if cfg.final_seeds_per_size > 0:
        plan = episode_plan(cfg, None)
        rewards, terminated = ev.run(list(policies.values()), plan)
        results = {}
        for (label, _), r, term in zip(policies.items(), rewards, terminated, strict=True):
            paired = r - rewards[0]  # common episodes: the difference is much less noisy
            results[label] = {
                "objective": objective(r),
                "objective_se": objective_se(r),
                "minus_best": objective(paired),
                "minus_best_se": objective_se(paired),
                "per_size": {
                    s.label: float(np.mean(row)) for s, row in zip(cfg.sizes, r, strict=True)
                },
                "n_terminated": int(term.sum()),
            }
        ranking = sorted(results, key=lambda k: -results[k]["objective"])
        final = {
            "episodes_per_size": cfg.final_seeds_per_size,
            "plan": [[list(e) for e in eps] for eps in plan],
            "results": results,
            "ranking": ranking,
            "wall_s": round(time.perf_counter() - t, 3),
        }
        meta["final_objective"] = results["best"]["objective"]
        meta["final_objective_se"] = results["best"]["objective_se"]
        meta["final_episodes_per_size"] = cfg.final_seeds_per_size
    best_law = cfg.make_law(state["best"]["params"])
    mean_law = cfg.make_law(mean)
    save_law(best_law, out / "best_law.json", _json_safe(meta))
    mean_meta = {
        "source": "flockenv search-law (final CMA-ES mean)",
        "config": meta["config"],
        "generation": state["generation"],
        "sigma": float(es.sigma),
        "evaluations": state["evals"],
        "episodes": state["episodes"],
        "code_version": version,
    }
    if final is not None:
        mean_meta["final_objective"] = final["results"]["cma_mean"]["objective"]
        mean_meta["final_objective_se"] = final["results"]["cma_mean"]["objective_se"]
        mean_meta["final_episodes_per_size"] = cfg.final_seeds_per_size
    save_law(mean_law, out / "mean_law.json", _json_safe(mean_meta))
    return {
        "config": cfg.to_dict(),
        "generations": state["generation"],
        "evaluations": state["evals"],
        "episodes": state["episodes"],
        "stop": state["stop"],
        "search_wall_s": round(state["wall_s"], 3),
        "code_version": version,
        "best": {**state["best"], "law": repr(best_law)},
        "cma_mean": {"params": mean, "sigma": float(es.sigma), "law": repr(mean_law)},
        "final": final,
    }


# ---------------------------------------------------------------------------- CLI
def _f(x: Any, spec: str = ".5f") -> str:
    return format(x, spec) if isinstance(x, int | float) and math.isfinite(x) else "n/a"


def _report(summary: Mapping[str, Any], out: Path) -> str:
    best = summary["best"]
    lines = [
        f"search-law: {summary['generations']} generations, {summary['evaluations']} "
        f"candidates, {summary['episodes']} episodes"
        + (f" (CMA-ES stopped: {summary['stop']})" if summary.get("stop") else ""),
        f"best law: {best['law']} (best since generation {best['generation']}, objective "
        f"{_f(best['objective'])} +- {_f(best['objective_se'])} there"
        + (
            f", {best['later_sum'] / best['later_n']:.5f} mean of {best['later_n']} later "
            "generations)"
            if best.get("later_n")
            else ")"
        ),
        f"CMA mean: {summary['cma_mean']['law']} (sigma {summary['cma_mean']['sigma']:.3g})",
    ]
    final = summary.get("final")
    if final:
        lines.append(f"final re-evaluation ({final['episodes_per_size']} fresh episodes per size):")
        for label in final["ranking"]:
            r = final["results"][label]
            sizes = ", ".join(f"{k}: {v:.4f}" for k, v in r["per_size"].items())
            diff = (
                f"  best {_f(-r['minus_best'], '+.5f')} +- {_f(r['minus_best_se'])}"
                if label != "best"
                else " " * 27
            )
            obj = f"{_f(r['objective'], '+.5f')} +- {_f(r['objective_se'])}"
            lines.append(
                f"  {label:26s} {obj}{diff}  ({sizes})"
                + (f"  [{r['n_terminated']} unstable]" if r["n_terminated"] else "")
            )
    lines.append(f"outputs in {out}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``flockenv search-law [CONFIG] [key=value ...]``; returns the exit status."""
    parser = argparse.ArgumentParser(
        prog="flockenv search-law",
        description="CMA-ES search of a parametric speed-control law (agents/search_law.py).",
    )
    parser.add_argument(
        "config",
        nargs="?",
        default=str(DEFAULT_CONFIG),
        help="search YAML (default: configs/search/default.yaml)",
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
    args = parser.parse_intermixed_args(argv)
    if args.config is not None and "=" in args.config and not Path(args.config).exists():
        args.overrides.insert(0, args.config)
        args.config = str(DEFAULT_CONFIG)
    try:
        overrides = list(args.overrides)
        if args.out:
            overrides.append(f"output={args.out}")
        if args.workers is not None:
            overrides.append(f"workers={args.workers}")
        cfg = load_config(args.config, overrides)
        summary = run_search(cfg, progress=not args.quiet, restart=args.restart)
    except (ConfigError, OSError) as exc:
        print(f"flockenv search-law: configuration error: {exc}", file=sys.stderr)
        return 2
    if summary.get("new_generations") == 0 and not args.quiet:
        print("search-law: already finished (rerun with --restart or more cma.generations)")
    print(_report(summary, Path(cfg.output)))
    return 0


__all__ = [
    "BAD_OBJECTIVE",
    "CMASpec",
    "DEFAULT_ENV",
    "Evaluator",
    "SearchConfig",
    "episode_plan",
    "evaluate_candidates",
    "law_policy",
    "load_config",
    "main",
    "objective",
    "objective_se",
    "run_search",
]

if __name__ == "__main__":
    raise SystemExit(main())
