r"""What an ES run is: :class:`ESConfig` (``configs/es/*.yaml``) and its seed scheme.

Config keys (unknown keys raise :class:`~flockenv.config.ConfigError`)
----------------------------------------------------------------------
=========================  ==============================================================
key                        meaning (default)
=========================  ==============================================================
``family``                 ``poly``, ``mlp``, ``actor`` (:mod:`agents.es.fitness`) (``poly``)
``family_options``         the family's options (poly: ``degree``; mlp: ``hidden``,
                           ``a_scale``, ``input_scale``; actor: ``train_config``,
                           ``center``, ``scale``) (``{}``)
``start``                  ``zero`` (no force) or ``linear`` (``g = 0.1``; not for
                           ``actor``) (``zero``)
``eval_config``            the task's evaluation (``configs/eval/flock_v2.yaml``)
``eval_overrides``         ``key=value`` overrides of it (smoke: short episodes) (``[]``)
``sizes``                  flock sizes (``null``: the evaluation's)
``popsize``                candidates per generation, even: mirrored pairs (8)
``k_seeds``                seeds per size per generation, shared by all candidates (4)
``seed``                   seed of CMA-ES's sampling generator (0)
``seed_base``              training seeds ``seed_base + seed_stride * generation + k`` (10**6)
``seed_stride``            (1000; ``k_seeds`` must be below it)
``validation_seeds``       fixed seeds the incumbent is re-scored on (``[900000 .. 900007]``)
``validate_every``         generations between validations (1)
``sigma0``                 CMA-ES's initial step size (parameter units) (0.05)
``diagonal``               separable CMA-ES (``CMA_diagonal=True``) (``false``)
``cma_options``            further ``cma`` options (``{}``)
``max_generations``        budget (20)
``sigma_stop_fraction``    stop needs ``sigma < fraction * sigma0`` (0.2)
``min_generations``        no convergence stop before this many generations (4)
``workers``                processes (2; the machine has 2 cores); with ``backend: ray``
                           the CPUs of a Ray instance started here and the number of
                           lock-step batches of the small flocks
``backend``                ``local`` (spawned processes) or ``ray`` (Ray tasks, e.g. on a
                           cluster: :class:`flockenv.parallel.RayPool`); results do not
                           depend on it (``local``)
``address``                the Ray cluster to join (``auto``, ``host:6379``); ``null``
                           starts a local Ray instance (``null``; ``backend: ray`` only)
``output``                 output folder (``runs/es/default``)
``tensorboard``            TensorBoard scalars when tensorboard imports (``true``)
``unstable``               how a candidate whose run became unstable (a runaway speed
                           ended its burn-in or episode) is scored: ``score``, its
                           evaluation reward, the mean over the steps it ran; ``fail``,
                           the fitness ``BAD_FITNESS`` (below every stable candidate) and,
                           for the incumbent, no validated value (``score``; see below)
=========================  ==============================================================

Why ``unstable: fail``: under ``score`` a law that runs away within a few tens of time
units is scored on its first, still near-stationary, steps and escapes the drift
penalty of the rest of the episode. Measured on two validation seeds: the incumbent of
``flock_v1_poly.yaml`` seed 1, c = (-0.001, +0.011, -0.005), became unstable in the
burn-in at both sizes (after 16-77 time units) and scored +0.51, above the
marginal-like c = (0, 0, 0.08) (+0.41, stable) and zero force (-2.84, stable). ``score``
is the default so that the runs made under it resume and reproduce.

Seed scheme
-----------
Generation ``g`` (1, 2, ...) scores every candidate on the seeds
``seed_base + seed_stride * g + k``, ``k = 0 .. k_seeds - 1``, at every size (common random
numbers: the same warm starts and noise for every candidate of the generation; a fresh set
each generation). The validation seeds are fixed for the whole run. :func:`check_seeds`
rejects a config whose training stream (up to ``max_generations``) or validation seeds
meet each other or any seed set of ``configs/eval/*.yaml`` or of a study's
``docs/studies/*/configs/eval/*.yaml`` (evaluation and confirmation seeds are never trained or
validated on).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from flockenv.config import (
    ConfigError,
    load_dataclass_config,
    load_yaml_mapping,
    resolve_config,
)
from flockenv.parallel import POOL_BACKENDS

ROOT = Path(__file__).resolve().parents[2]
EVAL_CONFIGS_DIR = ROOT / "configs" / "eval"
#: The studies' evaluation configs (the flock_v1 confirmations, the final ES evaluation).
STUDY_EVAL_CONFIGS = "docs/studies/*/configs/eval/*.yaml"
FAMILY_NAMES = ("poly", "mlp", "actor")
STARTS = ("zero", "linear")
#: How a candidate with an unstable run is scored (the ``unstable`` key).
UNSTABLE = ("score", "fail")


@dataclass(frozen=True)
class ESConfig:
    """A group-level ES run (module docstring for the keys)."""

    family: str = "poly"
    family_options: dict = field(default_factory=dict)
    start: str = "zero"
    eval_config: str = "configs/eval/flock_v2.yaml"
    eval_overrides: tuple = ()
    sizes: tuple | None = None
    popsize: int = 8
    k_seeds: int = 4
    seed: int = 0
    seed_base: int = 10**6
    seed_stride: int = 1000
    validation_seeds: tuple = tuple(range(900_000, 900_008))
    validate_every: int = 1
    sigma0: float = 0.05
    diagonal: bool = False
    cma_options: dict = field(default_factory=dict)
    max_generations: int = 20
    sigma_stop_fraction: float = 0.2
    min_generations: int = 4
    workers: int = 2
    backend: str = "local"
    address: str | None = None
    output: str = "runs/es/default"
    tensorboard: bool = True
    unstable: str = "score"

    def __post_init__(self) -> None:
        if self.family not in FAMILY_NAMES:
            raise ConfigError(f"family={self.family!r}: must be one of {list(FAMILY_NAMES)}")
        if self.unstable not in UNSTABLE:
            raise ConfigError(f"unstable={self.unstable!r}: must be one of {list(UNSTABLE)}")
        if self.backend not in POOL_BACKENDS:
            raise ConfigError(f"backend={self.backend!r}: must be one of {list(POOL_BACKENDS)}")
        if self.address is not None and self.backend != "ray":
            raise ConfigError(
                f"address={self.address!r}: only for backend: ray (backend is {self.backend!r})"
            )
        if self.start not in STARTS:
            raise ConfigError(f"start={self.start!r}: must be one of {list(STARTS)}")
        if self.family == "actor" and self.start != "zero":
            raise ConfigError(
                f"start={self.start!r}: the actor family starts from 'zero' only (its hidden "
                "features depend on every input, so there is no least-squares linear start)"
            )
        for key in ("popsize", "k_seeds", "validate_every", "max_generations", "workers"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"{key}={v!r}: must be an integer >= 1")
        if self.popsize < 2 or self.popsize % 2:
            raise ConfigError(f"popsize={self.popsize}: must be even (mirrored pairs), >= 2")
        if self.k_seeds >= self.seed_stride:
            raise ConfigError(f"k_seeds={self.k_seeds}: must be < seed_stride={self.seed_stride}")
        if not self.sigma0 > 0:
            raise ConfigError(f"sigma0={self.sigma0!r}: must be > 0")
        if not 0 < self.sigma_stop_fraction < 1:
            raise ConfigError(f"sigma_stop_fraction={self.sigma_stop_fraction!r}: in (0, 1)")
        if not self.validation_seeds:
            raise ConfigError("validation_seeds: at least one seed is needed")
        object.__setattr__(self, "validation_seeds", tuple(int(s) for s in self.validation_seeds))
        object.__setattr__(self, "eval_overrides", tuple(str(s) for s in self.eval_overrides))
        if self.sizes is not None:
            object.__setattr__(self, "sizes", tuple(self.sizes))

    def generation_seeds(self, generation: int) -> list[int]:
        """The seeds every candidate of ``generation`` (1-based) is scored on."""
        return [
            self.seed_base + self.seed_stride * int(generation) + k for k in range(self.k_seeds)
        ]

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping (JSON-ready)."""
        out = dict(self.__dict__)
        for k in ("eval_overrides", "validation_seeds", "sizes"):
            if out[k] is not None:
                out[k] = list(out[k])
        return out


def eval_seed_sets(folder: Path | None = None) -> dict[str, set[int]]:
    """Every seed of every evaluation config (top-level ``seeds`` and per size).

    ``folder``'s ``*.yaml``; by default ``configs/eval/*.yaml`` and every study's
    ``docs/studies/*/configs/eval/*.yaml``. Keyed by the path (relative to the checkout).
    """
    if folder is None:
        paths = sorted(EVAL_CONFIGS_DIR.glob("*.yaml")) + sorted(ROOT.glob(STUDY_EVAL_CONFIGS))
    else:
        paths = sorted(Path(folder).glob("*.yaml"))
    out: dict[str, set[int]] = {}
    for path in paths:
        data = load_yaml_mapping(path)
        seeds = {int(s) for s in data.get("seeds") or ()}
        for size in data.get("sizes") or ():
            if isinstance(size, dict):
                seeds |= {int(s) for s in size.get("seeds") or ()}
        try:
            name = path.resolve().relative_to(ROOT).as_posix()
        except ValueError:
            name = str(path)
        out[name] = seeds
    return out


def check_seeds(cfg: ESConfig, generations: int | None = None) -> None:
    """Training stream, validation seeds and evaluation seed sets must be disjoint.

    Raises:
        ConfigError: an overlap (the message names the seeds and the file).
    """
    gens = cfg.max_generations if generations is None else generations
    train = {s for g in range(1, gens + 1) for s in cfg.generation_seeds(g)}
    val = set(cfg.validation_seeds)
    if train & val:
        raise ConfigError(f"validation_seeds meet the training seeds: {sorted(train & val)[:5]}")
    for name, seeds in eval_seed_sets().items():
        for what, mine in (("training", train), ("validation", val)):
            hit = mine & seeds
            if hit:
                raise ConfigError(f"{what} seeds {sorted(hit)[:5]} are evaluation seeds of {name}")


def load_config(path: str | Path, overrides: Sequence[str] = ()) -> ESConfig:
    """Read ``configs/es/*.yaml`` plus ``key=value`` overrides; check its seeds."""

    def as_tuples(data: dict[str, Any]) -> None:
        for key in ("eval_overrides", "validation_seeds"):
            if key in data and data[key] is not None:
                data[key] = tuple(data[key])

    return load_dataclass_config(
        ESConfig, resolve_config(path), list(overrides), prepare=as_tuples, validate=check_seeds
    )


__all__ = ["ESConfig", "check_seeds", "eval_seed_sets", "load_config", "replace"]
