r"""Inputs of the correlation-control frontier: its config and the controllers it reads.

``configs/frontier/*.yaml`` maps onto :class:`FrontierConfig` (unknown keys, also
nested, raise :class:`~flockenv.config.ConfigError`); :func:`load_config` reads one
plus dotted ``key=value`` overrides (``workers=1``, ``seeds=[0]``,
``families.linear=[0.01,0.1]``, ``sim.T=1.0e-3``, ``reference.kind=simulated``).
Sections:

================  ===========================================================================
``name``          free text (logs, report title)
``out``           output folder (``frontier.csv``, ``.png``, ``.json``, ``.md``, ``learned/``)
``store``         sweep store of the family runs (``null``: ``<out>/store``)
``sim``           :class:`~flockenv.sim.SimConfig` physics shared by every run (``J, r_c,
                  v0, T, dt, neighbours, ...``; not ``control, g, lam, L, box``)
``run``           :class:`~flockenv.simulate.RunConfig` defaults of every size (``steps,
                  thermalize, sample_every, corr_every, checkpoint_every, dr, ...``; not
                  ``seed, output``)
``sizes``         boxes: ``L`` (a cube), ``[L1, L2, L3]`` or ``{box: [..], steps: ..}``
                  (run keys per size); see :class:`SizeRun`
``seeds``         seeds, shared by every controller
``families``      ``{linear: [g, ..], quartic: [g, ..], marginal: [lam, ..]}``
``learned``       controller specs (:func:`agents.analyze.config.load`): law files, PPO
                  run dirs, ``baseline:...``; or ``{spec: .., label: ..}``
``env``           env arguments of the learned controllers' episodes that are not
                  physics (``substeps``, ``a_max``, ...); a PPO run's own go on top
``reference``     :class:`ReferenceSpec`: where ``xi_ref`` comes from
``stats``         :class:`StatsSpec`: batch means and the stationarity test
``dominance``     :class:`DominanceSpec`: the error-bar multiple of the verdict
``workers``, ``threads_per_worker``
================  ===========================================================================

Where each quantity is measured: the drift ``<s>/v0 - 1`` and ``Var(s)/v0^2`` at the
box with the fewest birds (``N_min``, where a finite flock's group speed moves most),
the correlation length at the box with the longest side (``L_max``, where a
scale-free ``xi`` is longest). Both must be unambiguous, and every size must be one
of them (a third size would be run and never used).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from flockenv.config import (
    BoxSize,
    ConfigError,
    dataclass_from_dict,
    field_names,
    load_dataclass_config,
)
from flockenv.sim import SimConfig
from flockenv.simulate import RunConfig

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_CONFIG = ROOT / "configs" / "frontier" / "quick.yaml"

#: Family name -> (SimConfig ``control``, name of its parameter).
FAMILIES: dict[str, tuple[str, str]] = {
    "linear": ("linear", "g"),
    "quartic": ("quartic", "g"),
    "marginal": ("marginal", "lam"),
}

#: SimConfig fields a frontier sets itself (per family, per size).
SIM_RESERVED = ("control", "g", "lam", "L", "box")
#: RunConfig fields a frontier sets itself (per seed, per point of the store).
RUN_RESERVED = ("seed", "output")
#: Env fields of the learned controllers' episodes that the frontier sets itself.
ENV_RESERVED = (
    "corr_every",
    "corr_dr",
    "corr_min_pairs",
    "corr_method",
    "max_cycles",
    "warm_start",
    "warm_start_seed",
    "L",
    "box",
)


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _box(value: Any, where: str) -> tuple[int, int, int]:
    """A size as its box: ``L`` (cube) or ``[L1, L2, L3]`` of positive integers."""
    if isinstance(value, int) and not isinstance(value, bool):
        sides: Sequence[Any] = (value, value, value)
    elif isinstance(value, Sequence) and not isinstance(value, str) and len(value) == 3:
        sides = value
    else:
        raise ConfigError(
            f"{where}={value!r}: a size is a cube side L (an integer) or a box [L1, L2, L3]"
        )
    if any(isinstance(v, bool) or not isinstance(v, int) or v < 1 for v in sides):
        raise ConfigError(f"{where}={value!r}: box sides must be positive integers")
    return (int(sides[0]), int(sides[1]), int(sides[2]))


@dataclass(frozen=True)
class SizeRun(BoxSize):
    """One flock size and its run lengths.

    Attributes:
        box: ``(L1, L2, L3)`` (density 1: ``N = L1 L2 L3``).
        run: RunConfig keys of this size on top of the config's ``run`` section.
    """

    box: tuple[int, int, int]
    run: dict = field(default_factory=dict)

    @property
    def label(self) -> str:
        """``3x3x3``-style label."""
        return "x".join(str(s) for s in self.box)

    @classmethod
    def parse(cls, value: Any, index: int) -> SizeRun:
        """A ``sizes`` entry: ``L``, ``[L1, L2, L3]`` or ``{box|L: .., <run keys>}``."""
        where = f"sizes[{index}]"
        if not isinstance(value, Mapping):
            return cls(_box(value, where))
        data = dict(value)
        if ("box" in data) == ("L" in data):
            raise ConfigError(f"{where}: give exactly one of 'box' or 'L' (got {sorted(data)})")
        box = _box(data.pop("box") if "box" in data else data.pop("L"), where)
        _check_run_keys(data, where)
        return cls(box, data)


def _check_run_keys(data: Mapping[str, Any], where: str) -> None:
    known = field_names(RunConfig) - set(RUN_RESERVED)
    reserved = sorted(set(data) & set(RUN_RESERVED))
    if reserved:
        raise ConfigError(
            f"{where}: {reserved} are set by the frontier (seeds: the 'seeds' list; "
            "outputs: the store); remove them"
        )
    extra = sorted(set(data) - known)
    if extra:
        raise ConfigError(f"{where}: unknown run key(s) {extra}; valid: {sorted(known)}")


@dataclass(frozen=True)
class ReferenceSpec:
    """Where the massless reference ``xi_ref`` at ``L_max`` comes from.

    Attributes:
        kind: ``"theory"`` (:func:`flockenv.theory.massless_correlation_length` of the
            ``L_max`` box: eq. 17 on the expected ``C(r)`` of the massless Gaussian field)
            or ``"simulated"`` (a linear run at ``g`` in the same sweep, same seeds and
            run lengths: ``xi_ref`` its seed-mean ``xi``, with its error bar).
        g: stiffness of the simulated reference (small: nearly massless).
    """

    kind: str = "theory"
    g: float = 1.0e-4

    def __post_init__(self) -> None:
        if self.kind not in ("theory", "simulated"):
            raise ConfigError(f"reference.kind={self.kind!r}: must be 'theory' or 'simulated'")
        if not _is_number(self.g) or self.g <= 0:
            raise ConfigError(f"reference.g={self.g!r}: must be a number > 0")


@dataclass(frozen=True)
class StatsSpec:
    """Error bars and the stationarity test.

    Attributes:
        batches: batch means per run (and per half-run) of the within-run error bars.
        stationarity_sigmas: a run set is flagged non-stationary when its first- and
            second-half means of ``s`` (at ``N_min``) or of ``xi`` (at ``L_max``) differ
            by more than this many combined standard errors.
    """

    batches: int = 10
    stationarity_sigmas: float = 3.0

    def __post_init__(self) -> None:
        if isinstance(self.batches, bool) or not isinstance(self.batches, int) or self.batches < 2:
            raise ConfigError(f"stats.batches={self.batches!r}: must be an integer >= 2")
        if not _is_number(self.stationarity_sigmas) or self.stationarity_sigmas <= 0:
            raise ConfigError(
                f"stats.stationarity_sigmas={self.stationarity_sigmas!r}: must be a number > 0"
            )


@dataclass(frozen=True)
class DominanceSpec:
    """The dominance verdict (:func:`agents.frontier.report.dominance`).

    Attributes:
        sigmas: family A drifts less than B at a correlation where ``|drift_B| -
            |drift_A|`` exceeds this many combined standard errors.
        grid: points of the common ``xi_ratio`` range where the two are compared.
    """

    sigmas: float = 2.0
    grid: int = 201

    def __post_init__(self) -> None:
        if not _is_number(self.sigmas) or self.sigmas <= 0:
            raise ConfigError(f"dominance.sigmas={self.sigmas!r}: must be a number > 0")
        if isinstance(self.grid, bool) or not isinstance(self.grid, int) or self.grid < 2:
            raise ConfigError(f"dominance.grid={self.grid!r}: must be an integer >= 2")


@dataclass(frozen=True)
class LearnedSpec:
    """A learned (or any env-driven) controller drawn as a single marker.

    Attributes:
        spec: what :func:`agents.analyze.config.load` reads (law ``.json``, PPO run
            dir or ``model.zip``, ``baseline:...``).
        label: legend / CSV name (default: the loaded controller's label).
    """

    spec: str
    label: str | None = None


@dataclass(frozen=True)
class FrontierConfig:
    """A frontier run (see :mod:`agents.frontier`; YAML ``configs/frontier/*.yaml``).

    Attributes:
        name: free text.
        out: output folder.
        store: sweep store of the family runs (``None``: ``<out>/store``).
        sim: physics shared by every run.
        run: RunConfig defaults of every size.
        sizes: the boxes (:class:`SizeRun`).
        seeds: seeds.
        families: family name -> parameter values.
        learned: env-driven controllers (:class:`LearnedSpec`).
        env: non-physics env arguments of the learned controllers' episodes.
        reference: :class:`ReferenceSpec`.
        stats: :class:`StatsSpec`.
        dominance: :class:`DominanceSpec`.
        workers: parallel processes (2 cores: keep <= 2).
        threads_per_worker: numba threads per process.
    """

    name: str = "frontier"
    out: str = "runs/frontier"
    store: str | None = None
    sim: dict = field(default_factory=dict)
    run: dict = field(default_factory=dict)
    sizes: tuple = ()
    seeds: tuple = (0,)
    families: dict = field(default_factory=dict)
    learned: tuple = ()
    env: dict = field(default_factory=dict)
    reference: ReferenceSpec = ReferenceSpec()
    stats: StatsSpec = StatsSpec()
    dominance: DominanceSpec = DominanceSpec()
    workers: int = 2
    threads_per_worker: int = 1

    def __post_init__(self) -> None:
        self._check_sim()
        _check_run_keys(self.run, "run")
        sizes = tuple(
            s if isinstance(s, SizeRun) else SizeRun.parse(s, i) for i, s in enumerate(self.sizes)
        )
        object.__setattr__(self, "sizes", sizes)
        self._check_sizes()
        seeds = self.seeds
        if not seeds or any(isinstance(v, bool) or not isinstance(v, int) or v < 0 for v in seeds):
            raise ConfigError(f"seeds={list(seeds)!r}: a non-empty list of integers >= 0")
        if len(set(seeds)) != len(seeds):
            raise ConfigError(f"seeds={list(seeds)!r}: repeated seed")
        object.__setattr__(self, "seeds", tuple(int(s) for s in seeds))
        self._check_families()
        learned = tuple(_learned(v, i) for i, v in enumerate(self.learned))
        object.__setattr__(self, "learned", learned)
        for name in ("workers", "threads_per_worker"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"{name}={v!r}: must be an integer >= 1")
        self._check_env()

    # ------------------------------------------------------------ validation
    def _check_sim(self) -> None:
        reserved = sorted(set(self.sim) & set(SIM_RESERVED))
        if reserved:
            raise ConfigError(
                f"sim: {reserved} are set by the frontier (laws: 'families'; sizes: "
                "'sizes'); remove them"
            )
        SimConfig.from_dict({**self.sim, "control": "none"})  # raises naming the field

    def _check_sizes(self) -> None:
        if not self.sizes:
            raise ConfigError(
                "sizes: empty; give the box where the drift is measured (fewest birds) and "
                "the one where xi is measured (longest side), e.g. sizes: [[3,3,3], [64,4,4]]"
            )
        labels = [s.label for s in self.sizes]
        if len(set(labels)) != len(labels):
            raise ConfigError(f"sizes: repeated box in {labels}")
        n_min = min(s.N for s in self.sizes)
        if sum(s.N == n_min for s in self.sizes) > 1:
            raise ConfigError(
                f"sizes {labels}: several boxes have the fewest birds (N = {n_min}); the "
                "drift box must be unique: make one of them smaller"
            )
        l_max = max(s.L for s in self.sizes)
        if sum(s.L == l_max for s in self.sizes) > 1:
            raise ConfigError(
                f"sizes {labels}: several boxes have the longest side (L = {l_max}); the "
                "correlation box must be unique: make one of them longer"
            )
        used = {self.n_min_size.label, self.l_max_size.label}
        unused = [s.label for s in self.sizes if s.label not in used]
        if unused:
            raise ConfigError(
                f"sizes: {unused} is neither the box with the fewest birds "
                f"({self.n_min_size.label}) nor the one with the longest side "
                f"({self.l_max_size.label}); it would be run and never used: remove it"
            )
        for s in self.sizes:
            try:
                dataclass_from_dict(RunConfig, {**self.run, **s.run, "output": "x.npz"})
            except ConfigError as exc:
                raise ConfigError(f"sizes ({s.label}): {exc}") from exc
            try:
                SimConfig.from_dict({**self.sim, "box": s.box, "control": "none"})
            except ConfigError as exc:
                raise ConfigError(f"sizes ({s.label}): {exc}") from exc

    def _check_families(self) -> None:
        if not isinstance(self.families, Mapping):
            raise ConfigError("families: a mapping {linear: [g, ..], marginal: [lam, ..]}")
        if not self.families and not self.learned:
            raise ConfigError(
                f"families: empty; give at least one of {sorted(FAMILIES)} with a list of "
                "parameter values (or learned controllers)"
            )
        clean: dict[str, tuple[float, ...]] = {}
        for name, values in self.families.items():
            if name not in FAMILIES:
                raise ConfigError(f"families.{name}: unknown family; valid: {sorted(FAMILIES)}")
            pname = FAMILIES[name][1]
            if not isinstance(values, Sequence) or isinstance(values, str) or not values:
                raise ConfigError(
                    f"families.{name}={values!r}: empty; give a non-empty list of {pname} "
                    f"values (or remove the family)"
                )
            vals = []
            for v in values:
                if isinstance(v, str):
                    try:
                        v = float(v)
                    except ValueError as exc:
                        raise ConfigError(
                            f"families.{name}: {v!r} is not a number ({pname} > 0)"
                        ) from exc
                if not _is_number(v) or v <= 0:
                    raise ConfigError(f"families.{name}: {pname}={v!r} must be a number > 0")
                vals.append(float(v))
            if len(set(vals)) != len(vals):
                raise ConfigError(f"families.{name}={vals}: repeated value")
            clean[name] = tuple(vals)
        object.__setattr__(self, "families", clean)

    def _check_env(self) -> None:
        reserved = sorted(set(self.env) & set(ENV_RESERVED))
        if reserved:
            raise ConfigError(
                f"env: {reserved} are set by the frontier (from 'run' and 'sizes'); remove them"
            )
        from flockenv.env.config import SIM_FIELDS

        physics = sorted(set(self.env) & (set(SIM_FIELDS) | {"neighbours"}))
        if physics:
            raise ConfigError(
                f"env: {physics} are physics; put them in 'sim' (shared by every controller)"
            )
        for s in self.sizes:
            for ctrl in self.learned or (None,):
                self.learned_env(s, ctrl.spec if ctrl else None, seed=self.seeds[0])

    # --------------------------------------------------------------- derived
    @property
    def n_min_size(self) -> SizeRun:
        """The box with the fewest birds (drift and speed variance)."""
        return min(self.sizes, key=lambda s: s.N)

    @property
    def l_max_size(self) -> SizeRun:
        """The box with the longest side (correlation length)."""
        return max(self.sizes, key=lambda s: s.L)

    @property
    def v0(self) -> float:
        """Reference speed."""
        return float(self.sim.get("v0", SimConfig().v0))

    @property
    def store_dir(self) -> Path:
        """The sweep store (``store`` or ``<out>/store``)."""
        return Path(self.store) if self.store else Path(self.out) / "store"

    def sim_config(self, size: SizeRun, control: str = "none", **params: float) -> SimConfig:
        """The validated physics of one run."""
        return SimConfig.from_dict({**self.sim, "box": size.box, "control": control, **params})

    def run_config(self, size: SizeRun, seed: int = 0) -> RunConfig:
        """The validated run lengths of one size (output: a placeholder)."""
        data = {**self.run, **size.run, "seed": int(seed), "output": "placeholder.npz"}
        return dataclass_from_dict(RunConfig, data)

    def learned_env(self, size: SizeRun, spec: str | None, seed: int) -> dict[str, Any]:
        """The env arguments of one learned controller's episode (validated).

        The physics are ``sim`` with the size's box; ``xi`` refreshes every
        ``sample_every`` physics steps with the run's ``dr``, ``min_pairs_per_bird`` and
        ``corr_method`` (as in the family runs); the episode lasts ``thermalize +
        steps`` physics steps from the ``init`` state (no warm start), so every
        controller starts alike. The config's ``env`` goes on top, then the
        controller's own ``env_kwargs`` (a PPO run's ``substeps``, ``features``, ...).

        Raises:
            ConfigError: a run length is not a multiple of ``substeps`` (the message
                names the field), or an invalid env argument.
        """
        from flockenv.env.config import FlockEnvConfig

        run = self.run_config(size, seed)
        env: dict[str, Any] = {**self.sim, "box": list(size.box), **self.env, "features": []}
        if spec is not None:
            pol = load_controller(spec, self.v0)
            env.update(pol.env_kwargs)
            env["features"] = list(pol.features or [])
        sub = int(env.get("substeps", 1))
        for name in ("sample_every", "thermalize", "steps"):
            if isinstance(sub, int) and sub >= 1 and getattr(run, name) % sub:
                raise ConfigError(
                    f"run.{name}={getattr(run, name)} ({size.label}) is not a multiple of the "
                    f"learned controllers' substeps={sub}"
                    + (f" (from {spec!r})" if spec else " (env.substeps)")
                    + ": change one of them"
                )
        env.update(
            corr_every=max(1, run.sample_every // max(1, sub)),
            corr_dr=float(run.dr),
            corr_min_pairs=float(run.min_pairs_per_bird),
            corr_method=run.corr_method,
            max_cycles=max(1, (run.thermalize + run.steps) // max(1, sub)),
            warm_start="none",
        )
        return FlockEnvConfig.from_dict(env).to_dict()

    # ------------------------------------------------------------ I/O
    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> FrontierConfig:
        """Build from a mapping; unknown keys (also nested) raise :class:`ConfigError`."""
        data = dict(data)
        for key, sub in (
            ("reference", ReferenceSpec),
            ("stats", StatsSpec),
            ("dominance", DominanceSpec),
        ):
            if key in data:
                section = data[key]
                if section is not None and not isinstance(section, Mapping):
                    raise ConfigError(f"{key}: expected a mapping, got {section!r}")
                try:
                    data[key] = dataclass_from_dict(sub, dict(section or {}))
                except ConfigError as exc:
                    msg = str(exc)
                    raise ConfigError(msg if msg.startswith(key) else f"{key}: {msg}") from exc
        for key in ("sim", "run", "env", "families"):
            if key in data:
                section = data[key]
                if section is not None and not isinstance(section, Mapping):
                    raise ConfigError(f"{key}: expected a mapping, got {section!r}")
                data[key] = dict(section or {})
        for key in ("sizes", "seeds", "learned"):
            if key in data:
                v = data[key]
                if v is None:
                    v = []
                if isinstance(v, str | Mapping) or not isinstance(v, Sequence):
                    raise ConfigError(f"{key}={v!r}: expected a list")
                data[key] = tuple(v)
        return dataclass_from_dict(cls, data)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready copy."""
        from flockenv.io import json_safe

        out = asdict(self)
        out["sizes"] = [{"box": list(s.box), **s.run} for s in self.sizes]
        out["families"] = {k: list(v) for k, v in self.families.items()}
        return json_safe(out)


def _learned(value: Any, index: int) -> LearnedSpec:
    where = f"learned[{index}]"
    if isinstance(value, LearnedSpec):
        spec = value
    elif isinstance(value, str):
        spec = LearnedSpec(value)
    elif isinstance(value, Mapping):
        try:
            spec = dataclass_from_dict(LearnedSpec, dict(value))
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from exc
    else:
        raise ConfigError(f"{where}={value!r}: a controller spec (string) or {{spec, label}}")
    if not isinstance(spec.spec, str) or not spec.spec:
        raise ConfigError(f"{where}: spec must be a non-empty string")
    try:
        load_controller(spec.spec)
    except ValueError as exc:
        raise ConfigError(f"{where}: controller does not load: {exc}") from exc
    return spec


_LOADED: dict[tuple[str, float], Any] = {}


def load_controller(spec: str, v0: float = 1.0) -> Any:
    """:func:`agents.analyze.config.load`, cached per process (PPO models load once).

    Raises:
        ValueError: the spec cannot be loaded (the message names it).
    """
    key = (str(spec), float(v0))
    if key not in _LOADED:
        from agents.analyze.config import load

        _LOADED[key] = load(str(spec), v0=float(v0))
    return _LOADED[key]


def load_config(
    path: str | Path | None = None, overrides: Sequence[str] | Mapping[str, Any] = ()
) -> FrontierConfig:
    """Read a frontier YAML plus ``key=value`` overrides (dotted keys reach sections).

    Raises:
        ConfigError: an invalid value or unknown key (the message names it).
        FileNotFoundError: no such file.
    """
    return load_dataclass_config(FrontierConfig, path, overrides)


__all__ = [
    "DEFAULT_CONFIG",
    "FAMILIES",
    "ROOT",
    "ConfigError",
    "DominanceSpec",
    "FrontierConfig",
    "LearnedSpec",
    "ReferenceSpec",
    "SizeRun",
    "StatsSpec",
    "load_config",
    "load_controller",
]
