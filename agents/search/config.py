r"""What a law search is: its config, its episodes and its objective.

:class:`SearchConfig` (with its ``cma:`` section :class:`CMASpec`) is the validated
form of ``configs/search/*.yaml``; :func:`load_config` reads one plus ``key=value``
overrides. :func:`episode_plan` draws the episodes a generation is scored on and
:func:`objective` / :func:`objective_se` turn a candidate's episode rewards into its
score. The search loop is :mod:`agents.search.cma`; episodes run in
:mod:`agents.search.eval`.

Objective
---------
The objective of a candidate is the mean over ``sizes`` of the mean over its
``seeds_per_size`` episodes of :func:`flockenv.rollout.run_episode`\ ``(...)["reward"]``,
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

Config keys (``configs/search/*.yaml``; unknown keys raise ``ConfigError``)
--------------------------------------------------------------------------
=========================  =====================================================
key                        meaning (default)
=========================  =====================================================
``family``                 ``"poly"`` or ``"mlp"`` (``"poly"``)
``degree``                 K of ``poly`` (4)
``hidden``, ``scale``      H and output scale of ``mlp`` (8, 0.1)
``seed``                   seed of CMA-ES and of the episodes (0)
``sizes``                  flock sizes: ``L`` (cube) or ``[L1, L2, L3]``
                           (``[3, 4, [32, 4, 4]]``)
``seeds_per_size``         episodes per size per candidate (2)
``env``                    env overrides (``FlockEnvConfig`` keys except ``L``/``box``)
``task``                   named env defaults under ``env`` (``flock_v0``; ``flock_v1``)
``cma.generations``        generations (70)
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
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.laws import FAMILIES, MLPLaw, SpeedLaw, make_law
from baselines.evaluate import SizeSpec
from flockenv.config import (
    ConfigError,
    dataclass_from_dict,
    load_dataclass_config,
)
from flockenv.env.config import FlockEnvConfig, with_task

REPO = Path(__file__).resolve().parents[2]
DEFAULT_CONFIG = REPO / "configs" / "search" / "default.yaml"

#: Objective given to a candidate whose objective is not finite (rewards are O(0.1)).
BAD_OBJECTIVE = -100.0
#: ``SeedSequence`` streams of the episode plans (``[seed, stream, generation]``).
GEN_STREAM, FINAL_STREAM = 1, 2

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
        task: the env's named defaults under ``env`` (``"flock_v0"``: none, ``"flock_v1"``:
            :data:`flockenv.env.config.FLOCK_V1_DEFAULTS`).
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
    task: str = "flock_v0"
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
            return FlockEnvConfig.from_dict(with_task(self.task, {**self.env, **size.env_kwargs()}))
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
        if out["task"] == "flock_v0":
            del out["task"]  # the default; keeps older searches' configs (and resumes) equal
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
    return load_dataclass_config(SearchConfig, path, overrides)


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


__all__ = [
    "BAD_OBJECTIVE",
    "DEFAULT_CONFIG",
    "DEFAULT_ENV",
    "DEFAULT_REFERENCES",
    "FINAL_STREAM",
    "GEN_STREAM",
    "CMASpec",
    "SearchConfig",
    "episode_plan",
    "load_config",
    "objective",
    "objective_se",
]
