"""What an evaluation runs: the config dataclasses of ``flockenv evaluate`` and its YAML loader.

* :class:`EpisodeSpec` -- episode length per flock size;
* :class:`ThermalizeSpec` -- warm-start length per controller (capped by a budget);
* :class:`SizeSpec` -- one flock size (a cube side or a box, optionally its own seeds);
* :class:`EvalConfig` -- controllers x sizes x seeds on one env configuration, and the
  env config of each run (:meth:`EvalConfig.env_config`);
* :func:`load_config` -- an evaluation YAML (``configs/eval/*.yaml``) plus ``key=value``
  overrides.

Running the jobs lives in :mod:`baselines.eval_run`, the reports in
:mod:`baselines.eval_report`, the command line in :mod:`baselines.evaluate`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from baselines.controllers import builtin_law, make_controller
from flockenv.config import (
    BoxSize,
    ConfigError,
    apply_overrides,
    dataclass_from_dict,
    load_yaml_mapping,
)
from flockenv.env.batch import BATCH_MAX_N
from flockenv.env.config import FlockEnvConfig, with_task

#: The default evaluation (``flockenv evaluate`` without a config).
DEFAULT_CONFIG = Path(__file__).resolve().parents[1] / "configs" / "eval" / "baselines.yaml"


@dataclass(frozen=True)
class EpisodeSpec:
    """Episode length per size: ``clip(particle_steps / N, min_steps, max_steps)`` env steps."""

    min_steps: int = 3_000
    max_steps: int = 50_000
    particle_steps: float = 5.0e6

    def steps(self, n: int) -> int:
        """Env steps of an episode for ``n`` birds."""
        return int(min(self.max_steps, max(self.min_steps, round(self.particle_steps / n))))


@dataclass(frozen=True)
class ThermalizeSpec:
    """Warm-start length (time units) per controller, capped by a particle-step budget."""

    min_time: float = 30.0
    marginal_time: float = 60.0
    relax_factor: float = 3.0
    max_particle_steps: float = 1.0e7

    def target(self, spec: Mapping[str, Any]) -> float:
        """Wanted thermalisation time of a controller (time units)."""
        if spec["name"] in ("linear", "quartic"):
            g = float(spec["g"])
            return max(self.min_time, self.relax_factor / (2.0 * g)) if g > 0 else self.min_time
        if spec["name"] == "marginal":
            return self.marginal_time
        return self.min_time


@dataclass(frozen=True)
class SizeSpec(BoxSize):
    """One flock size: a box (density 1, ``N = L1 L2 L3``) and optionally its own seeds.

    YAML forms: ``8`` (cube), ``[48, 6, 6]`` (box; the paper's flocks are elongated,
    ``L1 / L2 ~ 6-8``), or ``{L: 3, seeds: [0, 1, 2, 3]}`` / ``{box: [...], seeds: [...]}``.
    ``L`` of ``xi / L`` is the longest side.
    """

    box: tuple[int, int, int]
    seeds: tuple[int, ...] | None = None

    @classmethod
    def parse(cls, item: Any) -> SizeSpec:
        """Build from a YAML item (see the class docstring)."""
        seeds = None
        if isinstance(item, Mapping):
            extra = sorted(set(item) - {"L", "box", "seeds"})
            if extra or ("L" in item) == ("box" in item):
                raise ConfigError(f"sizes: {dict(item)!r}: give exactly one of L or box (+ seeds)")
            seeds = item.get("seeds")
            if seeds is not None:
                if (
                    isinstance(seeds, int | str)
                    or not seeds
                    or any(isinstance(v, bool) or not isinstance(v, int) for v in seeds)
                ):
                    raise ConfigError(f"sizes: seeds={seeds!r}: must be a list of integers")
                seeds = tuple(int(v) for v in seeds)
            item = item["L"] if "L" in item else item["box"]
        if isinstance(item, bool):
            raise ConfigError(f"sizes: {item!r}: must be an integer L or a box [L1, L2, L3]")
        if isinstance(item, int):
            box = (item, item, item)
        elif isinstance(item, Sequence) and not isinstance(item, str) and len(item) == 3:
            box = tuple(item)
        else:
            raise ConfigError(f"sizes: {item!r}: must be an integer L or a box [L1, L2, L3]")
        if any(isinstance(v, bool) or not isinstance(v, int) or v < 3 for v in box):
            raise ConfigError(f"sizes: {item!r}: sides must be integers >= 3")
        return cls(tuple(int(v) for v in box), seeds)

    @property
    def label(self) -> str:
        """``8^3`` for a cube, ``48x6x6`` for a box."""
        a, b, c = self.box
        return f"{a}^3" if a == b == c else f"{a}x{b}x{c}"

    def env_kwargs(self) -> dict[str, Any]:
        """``{"L": L}`` for a cube, ``{"box": [...]}`` otherwise."""
        a, b, c = self.box
        return {"L": a, "box": None} if a == b == c else {"box": list(self.box)}


@dataclass(frozen=True)
class EvalConfig:
    """An evaluation: controllers x sizes x seeds on one env configuration.

    Attributes:
        task: the env's named defaults (``"flock_v0"`` or ``"flock_v1"``,
            :data:`flockenv.env.config.TASKS`) under ``env``.
        env: :class:`~flockenv.env.config.FlockEnvConfig` overrides shared by all runs
            (``L``, ``max_cycles`` and the warm-start fields are set per run).
        controllers: specs ``{"name": "linear", "g": 0.01}`` etc.
        sizes: flock sizes (:class:`SizeSpec`: cube sides, boxes, optional own seeds).
        seeds: default seeds; each run uses its seed for the warm start and the episode.
        episode: episode lengths.
        thermalize: warm-start lengths.
        workers: parallel processes (the machine has 2 cores: keep <= 2).
        threads_per_worker: numba threads per process.
        batch: episodes of one size stepped in lock step by one worker
            (:func:`flockenv.rollout.run_episodes_batched`: one batched kernel call per
            step for all of them). The records are bitwise those of ``batch: 1`` (one
            episode at a time) except the wall times; it pays at small ``N``, where the
            per-step Python cost dominates (measured: at ``N = 27`` a batch of 32 costs
            0.41x the wall time per episode of one at a time; at ``N = 1024`` a batch of
            4 costs 1.09x).
        batch_max_n: sizes with more birds than this run one episode at a time
            whatever ``batch`` says (default :data:`flockenv.env.batch.BATCH_MAX_N`, the
            bound the other batched paths use).
        output: output folder (``--out`` on the command line overrides it).
        cache_dir: snapshot cache (default: the env's default cache).
        reference: label of the controller checked against every linear one.
    """

    task: str = "flock_v0"
    env: dict = field(default_factory=dict)
    controllers: tuple = ()
    sizes: tuple = (3, 4, 6, 8, 12, 16)
    seeds: tuple = (0, 1)
    episode: EpisodeSpec = EpisodeSpec()
    thermalize: ThermalizeSpec = ThermalizeSpec()
    workers: int = 2
    threads_per_worker: int = 1
    batch: int = 1
    batch_max_n: int = BATCH_MAX_N
    output: str = "runs/eval/baselines"
    cache_dir: str | None = None
    reference: str = "marginal"

    def __post_init__(self) -> None:
        if not self.controllers:
            raise ConfigError("controllers: at least one controller spec is needed")
        for spec in self.controllers:
            try:
                make_controller(spec)
            except ValueError as exc:
                raise ConfigError(f"controllers: {exc}") from exc
        if not self.sizes:
            raise ConfigError("sizes: at least one size is needed")
        object.__setattr__(
            self,
            "sizes",
            tuple(SizeSpec.parse(v) if not isinstance(v, SizeSpec) else v for v in self.sizes),
        )
        vals = self.seeds
        if not vals or any(isinstance(v, bool) or not isinstance(v, int) for v in vals):
            raise ConfigError(f"seeds={list(vals)!r}: must be a non-empty list of integers")
        if isinstance(self.workers, bool) or not 1 <= int(self.workers) <= 64:
            raise ConfigError(f"workers={self.workers!r}: must be an integer >= 1")
        if int(self.threads_per_worker) < 1:
            raise ConfigError(f"threads_per_worker={self.threads_per_worker!r}: must be >= 1")
        if isinstance(self.batch, bool) or not isinstance(self.batch, int) or self.batch < 1:
            raise ConfigError(
                f"batch={self.batch!r}: must be an integer >= 1 (episodes per lock-step batch; "
                "1 runs them one at a time)"
            )
        n_max = self.batch_max_n
        if isinstance(n_max, bool) or not isinstance(n_max, int) or n_max < 1:
            raise ConfigError(f"batch_max_n={n_max!r}: must be an integer >= 1 (birds)")
        for size in self.sizes:
            self.env_config(size, self.controllers[0], 0, 1)  # raises ConfigError early

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> EvalConfig:
        """Build from a mapping; unknown keys (also nested) raise :class:`ConfigError`."""
        data = dict(data)
        if "episode" in data:
            data["episode"] = dataclass_from_dict(EpisodeSpec, dict(data["episode"] or {}))
        if "thermalize" in data:
            data["thermalize"] = dataclass_from_dict(ThermalizeSpec, dict(data["thermalize"] or {}))
        for key in ("controllers", "sizes", "seeds"):
            if key in data:
                data[key] = tuple(data[key])
        data["controllers"] = tuple(dict(c) for c in data.get("controllers", ()))
        if "env" in data:
            data["env"] = dict(data["env"] or {})
        return dataclass_from_dict(cls, data)

    def seeds_of(self, size: SizeSpec) -> tuple[int, ...]:
        """The seeds of one size (its own, else the default list)."""
        return size.seeds if size.seeds is not None else tuple(int(v) for v in self.seeds)

    def env_config(
        self, size: SizeSpec | int, spec: Mapping[str, Any], seed: int, steps: int
    ) -> FlockEnvConfig:
        """The env of one run (warm start = the controller's built-in law)."""
        if not isinstance(size, SizeSpec):
            size = SizeSpec.parse(size)
        n = size.N
        target = self.thermalize.target(spec)
        base = FlockEnvConfig.from_dict(with_task(self.task, {**self.env, **size.env_kwargs()}))
        # The budget cap never cuts below min_time: every controller gets at least
        # that long for its correlations to develop (what xi/L measures).
        floor = int(round(self.thermalize.min_time / base.dt))
        cap_steps = max(floor, int(self.thermalize.max_particle_steps // n))
        therm_steps = min(int(round(target / base.dt)), cap_steps)
        return base.replace(
            max_cycles=int(steps),
            warm_start_time=therm_steps * base.dt,
            warm_start_seed=int(seed),
            snapshot_dir=self.cache_dir,
            **builtin_law(spec),
        )


def load_config(
    path: str | Path | None = None, overrides: Sequence[str] | Mapping[str, Any] = ()
) -> EvalConfig:
    """Read an evaluation YAML plus ``key=value`` overrides (dotted keys reach sections).

    Example overrides: ``workers=1``, ``seeds=[0]``, ``episode.min_steps=2000``, ``env.T=0.02``.
    """
    data = load_yaml_mapping(path) if path is not None else {}
    apply_overrides(data, overrides)
    return EvalConfig.from_dict(data)


__all__ = [
    "DEFAULT_CONFIG",
    "EpisodeSpec",
    "EvalConfig",
    "SizeSpec",
    "ThermalizeSpec",
    "load_config",
]
