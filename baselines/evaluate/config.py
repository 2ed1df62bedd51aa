"""What an evaluation runs: the config dataclasses of ``flockenv evaluate`` and its YAML loader.

* :class:`EpisodeSpec` -- episode length per flock size;
* :class:`ThermalizeSpec` -- warm-start length per controller (capped by a budget);
* :class:`SizeSpec` -- one flock size (a cube side or a box, optionally its own seeds);
* :class:`EvalConfig` -- controllers (and policies) x sizes x seeds on one env
  configuration, and the env config of each run (:meth:`EvalConfig.env_config`,
  :meth:`EvalConfig.policy_env_config`);
* :func:`load_config` -- an evaluation YAML (``configs/eval/*.yaml``) plus ``key=value``
  overrides (and ``--policy`` specs).

A task with a protocol (:data:`flockenv.env.config.TASK_PROTOCOLS`: ``flock_v2``) supplies
the ``episode`` and ``thermalize`` sections a config leaves out (a section that is given
overrides the task's field by field), so an evaluation of ``flock_v2`` and the env's own
``max_cycles`` share one source.

Running the jobs lives in :mod:`baselines.evaluate.run`, the reports in
:mod:`baselines.evaluate.report`, the command line in :mod:`baselines.evaluate`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from baselines.controllers import builtin_law, controller_label, make_controller
from baselines.policy_spec import PolicySpec, parse_policy
from flockenv.config import (
    BoxSize,
    ConfigError,
    dataclass_from_dict,
    load_dataclass_config,
)
from flockenv.env.batch import BATCH_MAX_N
from flockenv.env.config import FlockEnvConfig, episode_steps, task_protocol, with_task

#: The default evaluation (``flockenv evaluate`` without a config).
DEFAULT_CONFIG = Path(__file__).resolve().parents[2] / "configs" / "eval" / "baselines.yaml"


@dataclass(frozen=True)
class EpisodeSpec:
    """Episode length per size: ``clip(particle_steps / N, min_steps, max_steps)`` env steps.

    The rule :func:`flockenv.env.config.episode_steps` (``flock_v2``'s ``max_cycles`` too).
    """

    min_steps: int = 3_000
    max_steps: int = 50_000
    particle_steps: float = 5.0e6

    def steps(self, n: int) -> int:
        """Env steps of an episode for ``n`` birds."""
        return episode_steps(n, self.min_steps, self.max_steps, self.particle_steps)


@dataclass(frozen=True)
class ThermalizeSpec:
    """Warm-start length (time units) per controller, capped by a particle-step budget.

    Attributes:
        min_time: every built-in law's shortest warm start (never cut by the cap).
        marginal_time: the marginal law's warm start.
        relax_factor: linear/quartic laws thermalise for ``max(min_time,
            relax_factor / (2 g))`` (the uniform speed mode relaxes at rate ``2 g``).
        max_particle_steps: cap of a warm start, ``N x`` physics steps (capped runs are
            flagged).
        policy_time: burn-in of a policy that is not a built-in law, under itself, after
            the reference controller's warm start (time units; ``None``: the longest
            built-in warm start without ``g``, ``max(min_time, marginal_time)``), capped
            like a warm start.
    """

    min_time: float = 30.0
    marginal_time: float = 60.0
    relax_factor: float = 3.0
    max_particle_steps: float = 1.0e7
    policy_time: float | None = None

    def __post_init__(self) -> None:
        t = self.policy_time
        if t is not None and (
            isinstance(t, bool) or not isinstance(t, int | float) or not t >= 0 or t == math.inf
        ):
            raise ConfigError(
                f"thermalize.policy_time={t!r}: must be a time >= 0 (or null: the longest "
                "built-in warm start)"
            )

    def policy_target(self) -> float:
        """Wanted burn-in of a policy (time units; :attr:`policy_time`)."""
        if self.policy_time is not None:
            return float(self.policy_time)
        return max(float(self.min_time), float(self.marginal_time))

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
        task: the env's named defaults (``"flock_v0"``, ``"flock_v1"`` or ``"flock_v2"``,
            :data:`flockenv.env.config.TASKS`) under ``env``; a task with a protocol
            (``flock_v2``) also gives the ``episode`` and ``thermalize`` defaults.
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
        reference: label of the controller checked against every linear one; the
            leaderboard's differences are against it, and policies start from its warm
            start.
        policies: policies that are not built-in laws (:mod:`baselines.policy_spec`: PPO
            run folders, law files, ``module:callable``, Python callables), run on the
            same sizes and seeds: each starts from the reference controller's warm-start
            snapshot, burns in under itself (``thermalize.policy_time``, recorded), then
            runs the measured episode of the same length in time.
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
    policies: tuple = ()

    def __post_init__(self) -> None:
        if not self.controllers:
            raise ConfigError("controllers: at least one controller spec is needed")
        for spec in self.controllers:
            try:
                make_controller(spec)
            except ValueError as exc:
                raise ConfigError(f"controllers: {exc}") from exc
        if isinstance(self.policies, str | Mapping) or callable(self.policies):
            raise ConfigError(f"policies={self.policies!r}: must be a list of policy specs")
        object.__setattr__(
            self,
            "policies",
            tuple(parse_policy(p, f"policies[{i}]") for i, p in enumerate(self.policies)),
        )
        labels = [controller_label(c) for c in self.controllers]
        labels += [p.label for p in self.policies]
        dup = sorted({x for x in labels if labels.count(x) > 1})
        if dup:
            raise ConfigError(
                f"controllers/policies: labels {dup} appear twice; give each policy its own "
                "label ({policy: SPEC, label: NAME})"
            )
        if self.policies:
            self.reference_spec()  # raises ConfigError early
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
        for i, pol in enumerate(self.policies):
            try:
                self.policy_env_config(self.sizes[0], 0, 1).replace(**pol.env)
            except ConfigError as exc:
                raise ConfigError(f"policies[{i}] ({pol.label}): env: {exc}") from None

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> EvalConfig:
        """Build from a mapping; unknown keys (also nested) raise :class:`ConfigError`."""
        data = dict(data)
        task = data.get("task", cls.task)
        proto = task_protocol(task) if isinstance(task, str) else {}
        for key, section in (("episode", EpisodeSpec), ("thermalize", ThermalizeSpec)):
            given = data.get(key)
            if isinstance(given, section):
                continue
            if key in data or key in proto:
                # The task's protocol, field by field under what the config gives.
                merged = {**proto.get(key, {}), **dict(given or {})}
                data[key] = dataclass_from_dict(section, merged)
        for key in ("controllers", "sizes", "seeds"):
            if key in data:
                data[key] = tuple(data[key])
        if "policies" in data:
            pols = data["policies"]
            if pols is None:
                pols = ()
            if isinstance(pols, str | Mapping) or callable(pols):
                raise ConfigError(f"policies={pols!r}: must be a list of policy specs")
            data["policies"] = tuple(pols)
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

    def reference_spec(self) -> Mapping[str, Any]:
        """The reference controller's spec (its label, else the first of its name).

        Raises:
            ConfigError: no controller is the reference (policies need its warm start).
        """
        for key in (controller_label, lambda c: c["name"]):
            for spec in self.controllers:
                if key(spec) == self.reference:
                    return spec
        labels = [controller_label(c) for c in self.controllers]
        raise ConfigError(
            f"reference={self.reference!r}: not one of the controllers {labels}; policies start "
            "from the reference controller's warm start, so name one of them"
        )

    def policy_env_config(self, size: SizeSpec | int, seed: int, steps: int) -> FlockEnvConfig:
        """The env of a policy's run before its own arguments: the reference's warm start.

        Every policy starts from the snapshot the reference controller's run of this size
        and seed starts from (the same law, time and seed: one cached thermalisation).
        """
        return self.env_config(size, self.reference_spec(), seed, steps)

    def policy_burn_in(self, size: SizeSpec | int, policy: PolicySpec, dt: float) -> int:
        """Physics steps of a policy's burn-in at ``size``.

        ``round(target / dt)`` with ``target`` the policy's ``burn_in_time`` or
        :meth:`ThermalizeSpec.policy_target`, capped like a warm start at
        ``max(min_time / dt, max_particle_steps / N)``.
        """
        if not isinstance(size, SizeSpec):
            size = SizeSpec.parse(size)
        target = policy.burn_in_time
        if target is None:
            target = self.thermalize.policy_target()
        floor = int(round(self.thermalize.min_time / dt))
        cap_steps = max(floor, int(self.thermalize.max_particle_steps // size.N))
        return min(int(round(target / dt)), cap_steps)


def load_config(
    path: str | Path | None = None,
    overrides: Sequence[str] | Mapping[str, Any] = (),
    policies: Sequence[Any] = (),
) -> EvalConfig:
    """Read an evaluation YAML plus ``key=value`` overrides (dotted keys reach sections).

    Example overrides: ``workers=1``, ``seeds=[0]``, ``episode.min_steps=2000``, ``env.T=0.02``.
    ``policies`` (``--policy`` on the command line) are appended to the config's
    ``policies:`` list.
    """

    def add_policies(data: dict[str, Any]) -> None:
        data["policies"] = [*(data.get("policies") or ()), *policies]

    return load_dataclass_config(
        EvalConfig, path, overrides, prepare=add_policies if policies else None
    )


__all__ = [
    "DEFAULT_CONFIG",
    "EpisodeSpec",
    "EvalConfig",
    "SizeSpec",
    "ThermalizeSpec",
    "load_config",
]
