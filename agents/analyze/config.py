r"""Inputs of the controller analysis: its config and the controllers it reads.

``configs/analyze/*.yaml`` maps onto :class:`AnalyzeConfig` (unknown keys, also
nested, raise :class:`~flockenv.config.ConfigError`); :func:`load_config` reads one
plus dotted ``key=value`` overrides (``workers=1``, ``evaluation.seeds=[0]``,
``env.T=0.02``, ``probe.points=401``). Sections:

==============  ===========================================================================
``env``         :class:`~flockenv.env.config.FlockEnvConfig` arguments of the evaluation
                env; a controller's own ``env_kwargs`` go on top (:func:`policy_env`)
``probe``       :class:`ProbeSpec`: where and how finely ``f(v)`` is probed
                (:mod:`agents.analyze.shape`)
``typical``     :class:`TypicalSpec`: the episode giving typical in-flock observations
``evaluation``  :class:`EvalSpec`: sizes, seeds and times of the evaluation
                (:mod:`agents.analyze.eval`)
``plot``        :class:`PlotSpec`: reference laws of the force figure
``workers``, ``threads_per_worker``, ``output``, ``cache_dir``
==============  ===========================================================================

A controller is anything :func:`agents.policies.load_policy` reads; :func:`load` wraps
it so that a failure names the spec.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from agents.policies import LoadedPolicy, load_policy
from baselines.evaluate import SizeSpec
from flockenv.config import (
    ConfigError,
    dataclass_from_dict,
    load_dataclass_config,
)
from flockenv.env.config import FlockEnvConfig
from flockenv.io import json_safe

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_CONFIG = ROOT / "configs" / "analyze" / "default.yaml"


def _listify(v: Any) -> Any:
    return list(v) if isinstance(v, tuple) else v


@dataclass(frozen=True)
class ProbeSpec:
    """Where and how finely ``f`` is probed.

    Attributes:
        u_min: lowest probed speed (units of ``v0``).
        u_max: highest probed speed.
        points: probe points (odd keeps ``v0`` on the grid).
        delta: ``Delta / v0`` of the asymmetry, restoring force and marginality index.
        slope_h: step of the five-point derivative at ``v0`` (units of ``v0``).
        noise_floor: ``sigma_floor / max|f|`` of the fit likelihoods.
        couple_speed_diff: set ``speed_diff = u - typical neighbour speed``.
        sweep_points: values per feature in the sensitivity sweep.
    """

    u_min: float = 0.5
    u_max: float = 1.5
    points: int = 201
    delta: float = 0.2
    slope_h: float = 0.01
    noise_floor: float = 1e-6
    couple_speed_diff: bool = True
    sweep_points: int = 11

    def __post_init__(self) -> None:
        if not 0 < self.u_min < 1 < self.u_max:
            raise ConfigError(f"probe: need 0 < u_min < 1 < u_max, got {self.u_min}, {self.u_max}")
        if int(self.points) < 11:
            raise ConfigError(f"probe.points={self.points!r}: must be >= 11")
        if not 0 < self.delta < min(1 - self.u_min, self.u_max - 1) + 1e-12:
            raise ConfigError(f"probe.delta={self.delta!r}: must lie inside the probe range")
        if not 0 < self.slope_h <= 0.1:
            raise ConfigError(f"probe.slope_h={self.slope_h!r}: must be in (0, 0.1]")
        if not 0 <= self.noise_floor < 1:
            raise ConfigError(f"probe.noise_floor={self.noise_floor!r}: must be in [0, 1)")
        if int(self.sweep_points) < 2:
            raise ConfigError(f"probe.sweep_points={self.sweep_points!r}: must be >= 2")


@dataclass(frozen=True)
class TypicalSpec:
    """The short episode whose observations give the typical in-flock feature values.

    Attributes:
        L: cube side of its flock.
        steps: env steps.
        burn_in: first steps not recorded.
        seed: reset seed (and snapshot seed).
    """

    L: int = 6
    steps: int = 100
    burn_in: int = 20
    seed: int = 0

    def __post_init__(self) -> None:
        if int(self.L) < 3 or int(self.steps) < 1 or not 0 <= int(self.burn_in) < int(self.steps):
            raise ConfigError(
                f"typical: need L >= 3, steps >= 1, 0 <= burn_in < steps; got {asdict(self)}"
            )


@dataclass(frozen=True)
class EvalSpec:
    """Evaluation on the paper's axes (see :mod:`agents.analyze.eval`).

    Attributes:
        sizes: cube sides or boxes (:class:`baselines.evaluate.SizeSpec` forms).
        seeds: seeds (snapshot and episode), shared by all controllers.
        burn_in_time: discarded time units after the warm start.
        measure_time: measured time units.
        speed_every: env steps between single-bird speed histograms.
        baselines: baseline specs run on every controller's physics.
        hist_size: size whose speed distribution is plotted (default: the largest cube).
    """

    sizes: tuple = (5, 7, 10, (40, 5, 5))
    seeds: tuple = (100, 101)
    burn_in_time: float = 100.0
    measure_time: float = 200.0
    speed_every: int = 10
    baselines: tuple = (
        "baseline:linear:g=0.01",
        "baseline:linear:g=0.1",
        "baseline:marginal:lam=0.1",
    )
    hist_size: Any = None

    def __post_init__(self) -> None:
        if not self.sizes:
            raise ConfigError("evaluation.sizes: at least one size is needed")
        object.__setattr__(
            self,
            "sizes",
            tuple(
                v if isinstance(v, SizeSpec) else SizeSpec.parse(_listify(v)) for v in self.sizes
            ),
        )
        seeds = self.seeds
        if not seeds or any(isinstance(v, bool) or not isinstance(v, int) for v in seeds):
            raise ConfigError(f"evaluation.seeds={list(seeds)!r}: a non-empty list of integers")
        if self.burn_in_time < 0 or self.measure_time <= 0:
            raise ConfigError("evaluation: need burn_in_time >= 0 and measure_time > 0")
        if int(self.speed_every) < 1:
            raise ConfigError(f"evaluation.speed_every={self.speed_every!r}: must be >= 1")
        for spec in self.baselines:
            if not str(spec).startswith("baseline:"):
                raise ConfigError(f"evaluation.baselines: {spec!r} is not a baseline:... spec")
        if self.hist_size is not None:
            SizeSpec.parse(_listify(self.hist_size))

    @property
    def hist_label(self) -> str:
        """Size label of the plotted speed distribution."""
        if self.hist_size is not None:
            return SizeSpec.parse(_listify(self.hist_size)).label
        cubes = [s for s in self.sizes if len(set(s.box)) == 1] or list(self.sizes)
        return max(cubes, key=lambda s: s.N).label


@dataclass(frozen=True)
class PlotSpec:
    """Reference laws overlaid on the force plot.

    Attributes:
        linear_g: ``g`` of the linear reference; ``None``: the ``g`` whose restoring
            force at ``Delta`` equals that of the first analysed controller
            (``R / (2 Delta v0)``), 0.01 if that one is not restoring.
        marginal_lam: ``lam`` of the marginal reference.
    """

    linear_g: float | None = None
    marginal_lam: float = 0.1


@dataclass(frozen=True)
class AnalyzeConfig:
    """An analysis (see :mod:`agents.analyze`; YAML ``configs/analyze/*.yaml``).

    Attributes:
        env: :class:`~flockenv.env.config.FlockEnvConfig` arguments of the evaluation
            env (a controller's own ``env_kwargs`` go on top; sizes, ``max_cycles`` and
            the snapshot seed are set per run).
        probe: :class:`ProbeSpec`.
        typical: :class:`TypicalSpec`.
        evaluation: :class:`EvalSpec`.
        plot: :class:`PlotSpec`.
        workers: parallel processes of the evaluation (2 cores: keep <= 2).
        threads_per_worker: numba threads per process.
        output: output folder.
        cache_dir: snapshot cache (``None``: the env's default cache).
    """

    env: dict = field(default_factory=dict)
    probe: ProbeSpec = ProbeSpec()
    typical: TypicalSpec = TypicalSpec()
    evaluation: EvalSpec = EvalSpec()
    plot: PlotSpec = PlotSpec()
    workers: int = 2
    threads_per_worker: int = 1
    output: str = "runs/analyze"
    cache_dir: str | None = None

    def __post_init__(self) -> None:
        if isinstance(self.workers, bool) or not 1 <= int(self.workers) <= 64:
            raise ConfigError(f"workers={self.workers!r}: must be an integer >= 1")
        if int(self.threads_per_worker) < 1:
            raise ConfigError(f"threads_per_worker={self.threads_per_worker!r}: must be >= 1")
        FlockEnvConfig.from_dict(dict(self.env))  # raises ConfigError early

    @property
    def v0(self) -> float:
        """Nominal reference speed of the env."""
        return float(self.env.get("v0", 1.0))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> AnalyzeConfig:
        """Build from a mapping; unknown keys (also nested) raise :class:`ConfigError`."""
        data = dict(data)
        for key, sub in (
            ("probe", ProbeSpec),
            ("typical", TypicalSpec),
            ("evaluation", EvalSpec),
            ("plot", PlotSpec),
        ):
            if key in data:
                section = dict(data[key] or {})
                for k in ("sizes", "seeds", "baselines"):
                    if k in section and section[k] is not None:
                        section[k] = tuple(section[k])
                data[key] = dataclass_from_dict(sub, section)
        if "env" in data:
            data["env"] = dict(data["env"] or {})
        return dataclass_from_dict(cls, data)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready copy."""
        out = asdict(self)
        out["evaluation"]["sizes"] = [list(s.box) for s in self.evaluation.sizes]
        return json_safe(out)


def load_config(
    path: str | Path | None = None, overrides: Sequence[str] | Mapping[str, Any] = ()
) -> AnalyzeConfig:
    """Read an analysis YAML plus ``key=value`` overrides (dotted keys reach sections)."""
    return load_dataclass_config(AnalyzeConfig, path, overrides)


def load(spec: str, v0: float = 1.0) -> LoadedPolicy:
    """:func:`~agents.policies.load_policy` with errors that name ``spec``.

    Raises:
        ValueError: the spec cannot be loaded (message starts with the spec).
    """
    try:
        return load_policy(spec, v0=v0)
    except (ValueError, FileNotFoundError, OSError, KeyError) as exc:
        msg = str(exc)
        raise ValueError(msg if repr(str(spec)) in msg else f"{spec!r}: {msg}") from exc


def policy_env(cfg: AnalyzeConfig, policy: LoadedPolicy) -> dict[str, Any]:
    """The controller's env: the config's env with its own ``env_kwargs`` on top."""
    env = {**cfg.env, **policy.env_kwargs}
    if policy.features is not None:
        env["features"] = list(policy.features)
    elif "features" not in policy.env_kwargs:
        env["features"] = []
    return env


__all__ = [
    "DEFAULT_CONFIG",
    "ROOT",
    "AnalyzeConfig",
    "ConfigError",
    "EvalSpec",
    "PlotSpec",
    "ProbeSpec",
    "TypicalSpec",
    "load",
    "load_config",
    "policy_env",
]
