"""The training config of ``flockenv train`` (:class:`TrainConfig`) and its checks.

Every key of the YAML (see :mod:`agents.train.run` for the list and the defaults) is
a field of :class:`TrainConfig`; unknown keys raise :class:`~flockenv.config.ConfigError`.
Every ``ppo:`` value is checked and converted here, when the config is loaded and
before anything is written or trained (:func:`validate_ppo`, :data:`PPO_VALUE_SPECS`):
a bad value names the key and the expected type (``ppo.n_steps='abc': must be an
integer > 0``); numbers written as strings (``"3e-4"``) are converted.
"""

from __future__ import annotations

import inspect
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flockenv.config import (
    ConfigError,
    dataclass_from_dict,
    load_dataclass_config,
    resolve_config,
)
from flockenv.env.config import FlockEnvConfig, with_task

ROOT = Path(__file__).resolve().parents[2]
#: The default config as the docs name it (:func:`~flockenv.config.resolve_config`: the
#: file in the working directory, else the copy shipped with flockenv).
DEFAULT_CONFIG_NAME = "configs/train/default.yaml"
#: The checkout's copy (absent in a wheel install: load through ``resolve_config``).
DEFAULT_CONFIG = ROOT / DEFAULT_CONFIG_NAME

#: PPO defaults of this project (anything else of ``stable_baselines3.PPO`` may be set).
PPO_DEFAULTS: dict[str, Any] = {
    "learning_rate": 3e-4,
    "n_steps": 64,
    "batch_size": 4224,
    "n_epochs": 4,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "clip_range": 0.2,
    "ent_coef": 0.0,
    "vf_coef": 0.5,
    "max_grad_norm": 0.5,
    "policy_kwargs": {"net_arch": [64, 64], "log_std_init": -3.0},
}
#: The checks of the ``ppo:`` values (:func:`validate_ppo`): key -> (kind, condition).
#: Kinds: ``int``, ``float``, ``bool``, ``mapping``, ``class``; a trailing ``?`` allows
#: ``null``. Conditions: ``> x``, ``>= x``, ``(0, 1]``. A ``stable_baselines3.PPO``
#: argument missing here is checked against the type of its signature default.
PPO_VALUE_SPECS: dict[str, tuple[str, str]] = {
    "learning_rate": ("float", "> 0"),
    "n_steps": ("int", "> 0"),
    "batch_size": ("int", "> 1"),  # SB3 asserts batch_size > 1
    "n_epochs": ("int", "> 0"),
    "gamma": ("float", "(0, 1]"),
    "gae_lambda": ("float", "(0, 1]"),
    "clip_range": ("float", "> 0"),
    "clip_range_vf": ("float?", "> 0"),
    "normalize_advantage": ("bool", ""),
    "ent_coef": ("float", ">= 0"),
    "vf_coef": ("float", ">= 0"),
    "max_grad_norm": ("float", "> 0"),
    "use_sde": ("bool", ""),
    "sde_sample_freq": ("int", ">= -1"),
    "rollout_buffer_class": ("class?", ""),
    "rollout_buffer_kwargs": ("mapping?", ""),
    "target_kl": ("float?", "> 0"),
    "stats_window_size": ("int", "> 0"),
    "policy_kwargs": ("mapping?", ""),
}
#: The checked ``ppo.policy_kwargs`` values (the others go to the policy unchanged).
POLICY_KWARGS_SPECS: dict[str, tuple[str, str]] = {
    "log_std_init": ("float", ""),
    "ortho_init": ("bool", ""),
    "full_std": ("bool", ""),
    "use_expln": ("bool", ""),
    "squash_output": ("bool", ""),
    "share_features_extractor": ("bool", ""),
    "normalize_images": ("bool", ""),
    "features_extractor_kwargs": ("mapping?", ""),
    "optimizer_kwargs": ("mapping?", ""),
}
#: PPO arguments the trainer sets itself.
#: ``obs_norm`` values: ``"none"`` (raw observations) or ``"snapshots"`` (fixed per-column
#: standardisation from the training flocks' warm-start states, :mod:`agents.ctde`).
OBS_NORM = ("none", "snapshots")
#: ``exploration`` values: ``"bird"`` (SB3's noise, independent per slot) or ``"flock"``
#: (gSDE with one exploration matrix per flock, shared by its birds: :mod:`agents.ctde`).
EXPLORATION = ("bird", "flock")

PPO_RESERVED = {
    "policy",
    "env",
    "seed",
    "device",
    "tensorboard_log",
    "verbose",
    "_init_setup_model",
}


_NOUNS = {
    "int": "an integer",
    "float": "a number",
    "bool": "true or false",
    "mapping": "a mapping",
    "class": "a class (Python only, not YAML)",
}


def _describe(kind: str, cond: str) -> str:
    noun = _NOUNS[kind.rstrip("?")]
    text = f"{noun} in {cond}" if cond.startswith("(") else f"{noun} {cond}".rstrip()
    return text + (" or null" if kind.endswith("?") else "")


def _meets(x: float, cond: str) -> bool:
    if not cond:
        return True
    if cond == "(0, 1]":
        return 0 < x <= 1
    op, bound = cond.split()
    return x > float(bound) if op == ">" else x >= float(bound)


def check_value(name: str, value: Any, kind: str, cond: str = "") -> Any:
    """Validate and convert one config value.

    Numbers may be written as strings (``"3e-4"``: YAML 1.1 reads ``3e-4`` as one);
    an integer may be given as an integral float (``2.0e3``). Booleans are never
    numbers.

    Args:
        name: the key, for the message (``ppo.n_steps``).
        value: the value read from YAML or an override.
        kind: ``int``, ``float``, ``bool``, ``mapping`` or ``class``; a trailing ``?``
            also accepts ``None``.
        cond: ``""``, ``"> x"``, ``">= x"`` or ``"(0, 1]"`` (numbers only).

    Returns:
        The converted value (``int``, finite ``float``, ``bool``, ``dict``, a class or
        ``None``).

    Raises:
        ConfigError: ``"ppo.n_steps='abc': must be an integer > 0"``.
    """
    err = ConfigError(f"{name}={value!r}: must be {_describe(kind, cond)}")
    base = kind.rstrip("?")
    if value is None:
        if kind.endswith("?"):
            return None
        raise err
    if base == "bool":
        if isinstance(value, bool | np.bool_):
            return bool(value)
        raise err
    if base == "mapping":
        if isinstance(value, Mapping):
            return dict(value)
        raise err
    if base == "class":
        if isinstance(value, type):
            return value
        raise err
    if isinstance(value, bool | np.bool_):
        raise err
    if isinstance(value, str):
        try:
            x: float = float(value.strip())
        except ValueError:
            raise err from None
    elif isinstance(value, int | float | np.integer | np.floating):
        x = value
    else:
        raise err
    if base == "int":
        if isinstance(x, int | np.integer):
            out: float = int(x)
        elif math.isfinite(float(x)) and float(x).is_integer():
            out = int(x)
        else:
            raise err
    else:
        out = float(x)
        if not math.isfinite(out):
            raise err
    if not _meets(out, cond):
        raise err
    return out


def _spec_from_default(default: Any) -> tuple[str, str] | None:
    """The check of a PPO argument missing from :data:`PPO_VALUE_SPECS` (its default's type)."""
    if isinstance(default, bool):
        return ("bool", "")
    if isinstance(default, int):
        return ("int", "")
    if isinstance(default, float):
        return ("float", "")
    return None


def _layers(name: str, value: Any) -> list[int]:
    if not isinstance(value, list | tuple):
        raise ConfigError(f"{name}={value!r}: must be a list of integers > 0")
    return [check_value(f"{name}[{i}]", v, "int", "> 0") for i, v in enumerate(value)]


def _validate_policy_kwargs(kwargs: dict[str, Any]) -> dict[str, Any]:
    out = {}
    for key, value in kwargs.items():
        name = f"ppo.policy_kwargs.{key}"
        if key == "net_arch":
            if isinstance(value, Mapping):
                extra = sorted(set(value) - {"pi", "vf"})
                if extra:
                    raise ConfigError(f"{name}: unknown key(s) {extra}; allowed ['pi', 'vf']")
                value = {k: _layers(f"{name}.{k}", v) for k, v in value.items()}
            else:
                value = _layers(name, value)
        elif key in POLICY_KWARGS_SPECS:
            value = check_value(name, value, *POLICY_KWARGS_SPECS[key])
        out[key] = value
    return out


def validate_ppo(ppo: Mapping[str, Any]) -> dict[str, Any]:
    """Check and convert the ``ppo:`` section before anything is built, written or trained.

    Each value is checked against :data:`PPO_VALUE_SPECS` (the documented keys),
    else against the type of its ``stable_baselines3.PPO.__init__`` default; the
    checked ``policy_kwargs`` values are ``net_arch`` (a list of integers > 0, or
    ``{pi: [...], vf: [...]}``) and :data:`POLICY_KWARGS_SPECS`. Numbers written as
    strings (``"3e-4"``) are converted. Keys are checked by :class:`TrainConfig`.

    Args:
        ppo: the ``ppo:`` section.

    Returns:
        A new dict of converted values (what ``run.json`` records and PPO receives).

    Raises:
        ConfigError: a bad value; the message names ``ppo.<key>`` and the expected
            type, e.g. ``ppo.n_steps='abc': must be an integer > 0``.
    """
    import stable_baselines3

    params = inspect.signature(stable_baselines3.PPO.__init__).parameters
    out: dict[str, Any] = {}
    for key, value in ppo.items():
        spec = PPO_VALUE_SPECS.get(key)
        if spec is None and key in params:
            spec = _spec_from_default(params[key].default)
        if spec is not None:
            value = check_value(f"ppo.{key}", value, *spec)
        if key == "policy_kwargs" and value is not None:
            value = _validate_policy_kwargs(value)
        out[key] = value
    return out


#: The checks of :class:`TrainConfig`'s scalar keys (:func:`check_value`): key, kind, condition.
_SCALAR_SPECS: tuple[tuple[str, str, str], ...] = (
    ("seed", "int", ">= 0"),
    ("total_timesteps", "float", ">= 1"),
    ("checkpoint_every", "float", ">= 1"),
    ("action_scale", "float", "> 0"),
    ("torch_threads", "int", ">= 1"),
    ("numba_threads", "int", ">= 1"),
)

_SIZES_FORM = (
    "must be a list of training flock sizes, each a cube side L (N = L^3) or a box "
    "[L1, L2, L3], e.g. sizes=[3] or sizes=[4,6,8] or sizes=[3,[64,4,4]]"
)


def parse_sizes(value: Any) -> tuple:
    """The ``sizes`` key as a tuple of cube sides (``int``) and boxes (3-tuples of ``int``).

    Args:
        value: the YAML value (a list; its items integers or lists of three integers).

    Returns:
        The sizes as a tuple (boxes as tuples).

    Raises:
        ConfigError: not a list (``sizes=3``: ``must be a list of training flock sizes
            ... e.g. sizes=[3]``), or an item that is neither an integer nor a list of
            three integers; the message names the item (``sizes[1]``).
    """
    if not isinstance(value, list | tuple):
        raise ConfigError(f"sizes={value!r}: {_SIZES_FORM}")
    out: list[Any] = []
    for i, size in enumerate(value):
        name = f"sizes[{i}]"
        if isinstance(size, list | tuple):
            if len(size) != 3:
                raise ConfigError(
                    f"{name}={list(size)!r}: a box is a list of three sides [L1, L2, L3]"
                )
            out.append(
                tuple(check_value(f"{name}[{j}]", x, "int", "> 0") for j, x in enumerate(size))
            )
        else:
            try:
                out.append(check_value(name, size, "int", "> 0"))
            except ConfigError:
                raise ConfigError(
                    f"{name}={size!r}: a flock size is a cube side L (an integer) or a box "
                    "[L1, L2, L3]"
                ) from None
    return tuple(out)


def _feature_names(key: str, value: Any) -> tuple | None:
    """``actor_features`` / ``critic_features``: ``None`` or a tuple of feature names."""
    if value is None:
        return None
    if not isinstance(value, list | tuple) or not all(isinstance(f, str) for f in value):
        raise ConfigError(
            f"{key}={value!r}: must be a list of feature names (e.g. {key}=[speed, "
            "nbr_speed]) or null"
        )
    return tuple(value)


@dataclass(frozen=True)
class TrainConfig:
    """Validated training config (see the module docstring for the keys)."""

    seed: int = 0
    total_timesteps: float = 2.0e7
    sizes: tuple = (4, 6, 8)
    env: dict = field(default_factory=dict)
    #: The env's named defaults under ``env`` ("flock_v0": none; "flock_v1": its regime).
    task: str = "flock_v0"
    ppo: dict = field(default_factory=dict)
    actor_features: tuple | None = None
    critic_features: tuple | None = None
    action_scale: float = 1.0
    obs_norm: str = "none"
    torch_threads: int = 1
    numba_threads: int = 1
    checkpoint_every: float = 2.0e6
    output: str = "runs/train/default"
    #: Start from this trained run's policy (a run folder or its ``model.zip``) instead of
    #: a fresh initialisation (fine-tuning); ``None``: fresh.
    init_policy: str | None = None
    #: ``"bird"``: each slot explores on its own (SB3); ``"flock"``: gSDE whose noise
    #: matrix is shared by the birds of a flock (needs ``ppo.use_sde: true``).
    exploration: str = "bird"

    def __post_init__(self) -> None:
        # Typed scalars first: a list or a word where a number belongs names the key
        # (``numba_threads=[1]: must be an integer >= 1``), never a TypeError.
        for key, kind, cond in _SCALAR_SPECS:
            object.__setattr__(self, key, check_value(key, getattr(self, key), kind, cond))
        for key in ("output", "init_policy"):
            value = getattr(self, key)
            if key == "init_policy" and value is None:
                continue
            if not (isinstance(value, str) and value):
                null = " or null" if key == "init_policy" else ""
                raise ConfigError(
                    f"{key}={value!r}: must be a path (a non-empty string){null}; quote a path "
                    f"that YAML reads as a number: {key}='2024'"
                )
        object.__setattr__(self, "sizes", parse_sizes(self.sizes))
        for key in ("actor_features", "critic_features"):
            object.__setattr__(self, key, _feature_names(key, getattr(self, key)))
        if self.obs_norm not in OBS_NORM:
            raise ConfigError(
                f"obs_norm={self.obs_norm!r}: must be one of {list(OBS_NORM)} ('snapshots': "
                "standardise the policy's inputs with constants from the training flocks' "
                "warm-start states)"
            )
        if self.exploration not in EXPLORATION:
            raise ConfigError(
                f"exploration={self.exploration!r}: must be one of {list(EXPLORATION)} "
                "('flock': one gSDE noise matrix per flock, shared by its birds)"
            )
        if int(self.numba_threads) < 1:
            raise ConfigError(f"numba_threads={self.numba_threads}: must be >= 1")
        if int(self.torch_threads) < 1:
            raise ConfigError(f"torch_threads={self.torch_threads}: must be >= 1")
        if not self.sizes:
            raise ConfigError("sizes: need at least one training flock size")
        import stable_baselines3

        allowed = set(inspect.signature(stable_baselines3.PPO.__init__).parameters) - {"self"}
        unknown = sorted(set(self.ppo) - (allowed - PPO_RESERVED))
        if unknown:
            raise ConfigError(
                f"ppo: unknown or reserved key(s) {unknown}; allowed "
                f"{sorted(allowed - PPO_RESERVED)} (seed/device/env are set by the trainer)"
            )
        # Typed values (frozen dataclass: replace the section by its converted copy).
        object.__setattr__(self, "ppo", validate_ppo(self.ppo))
        if self.exploration == "flock" and self.ppo.get("use_sde") is not True:
            raise ConfigError(
                "exploration='flock' shares gSDE's exploration matrix within a flock: set "
                "ppo.use_sde: true (and optionally ppo.sde_sample_freq)"
            )
        # Fails early, naming the field, on a bad env key or value.
        envs = self.env_configs()
        if self.actor_features is not None:
            from agents.ctde import actor_mask

            try:
                actor_mask(envs[0].features, self.actor_features)
            except ValueError as exc:
                raise ConfigError(f"actor_features: {exc}") from None
        if self.critic_features is not None:
            from agents.ctde import column_mask

            try:
                column_mask(envs[0].features, self.critic_features, "critic_features")
            except ValueError as exc:
                raise ConfigError(f"critic_features: {exc}") from None

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TrainConfig:
        """Build from a mapping (YAML); unknown keys raise ConfigError."""
        data = dict(data)
        if "sizes" in data:
            data["sizes"] = parse_sizes(data["sizes"])
        for key in ("actor_features", "critic_features"):
            if key in data:
                data[key] = _feature_names(key, data[key])
        for key in ("env", "ppo"):
            if key in data:
                value = data[key] or {}
                if not isinstance(value, Mapping):
                    raise ConfigError(f"{key}: expected a mapping, got {type(value).__name__}")
                data[key] = dict(value)
        return dataclass_from_dict(cls, data)

    @property
    def ppo_kwargs(self) -> dict[str, Any]:
        """PPO arguments: project defaults, then the config's ``ppo:`` section."""
        out = {**PPO_DEFAULTS, **self.ppo}
        out["policy_kwargs"] = {
            **PPO_DEFAULTS["policy_kwargs"],
            **(self.ppo.get("policy_kwargs") or {}),
        }
        return out

    def env_configs(self) -> list[FlockEnvConfig]:
        """One validated env config per training flock."""
        out = []
        for size in self.sizes:
            geo = {"box": list(size), "L": None} if isinstance(size, tuple) else {"L": int(size)}
            env = {k: v for k, v in self.env.items() if k not in ("L", "box")}
            try:
                out.append(FlockEnvConfig.from_dict(with_task(self.task, {**env, **geo})))
            except ConfigError as exc:
                raise ConfigError(f"env (size {size}): {exc}") from None
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (round-trips through :meth:`from_dict`)."""
        d = asdict(self)
        d["sizes"] = [list(s) if isinstance(s, tuple) else s for s in self.sizes]
        if d["task"] == "flock_v0":
            del d["task"]  # the default: older runs' run.json stay equal
        if d["obs_norm"] == "none":
            del d["obs_norm"]  # likewise
        if d["init_policy"] is None:
            del d["init_policy"]  # likewise
        if d["exploration"] == "bird":
            del d["exploration"]  # likewise
        for key in ("actor_features", "critic_features"):
            if getattr(self, key) is not None:
                d[key] = list(getattr(self, key))
        return json.loads(json.dumps(d))


def load_config(
    path: str | Path | None = None, overrides: Sequence[str] | Mapping[str, Any] = ()
) -> TrainConfig:
    """Read a training YAML plus ``key=value`` overrides (``ppo.n_steps=32``, ``env.T=0.02``).

    Args:
        path: the YAML (:func:`~flockenv.config.resolve_config`: a path as the docs write
            it, ``configs/train/smoke.yaml``, also works outside a checkout); ``None``:
            :data:`DEFAULT_CONFIG_NAME`.
        overrides: ``key=value`` strings or a mapping (dotted keys, list indices).

    Raises:
        ConfigError: a bad key or value (naming it), or no such file.
    """
    path = resolve_config(DEFAULT_CONFIG_NAME if path is None else path)
    return load_dataclass_config(TrainConfig, path, overrides)


#: Reset seeds whose observations set ``obs_norm: snapshots``'s constants.
STANDARDISATION_SEEDS = tuple(range(8))


def observation_standardisation(cfg: TrainConfig) -> tuple[list[float], list[float]]:
    """``obs_norm: snapshots``: per-column center and scale of the training observations.

    The observation rows of every training flock after ``reset_array`` with each of
    :data:`STANDARDISATION_SEEDS` (the warm-start snapshots the episodes start from),
    pooled as PPO's batch pools them (one row per bird), through
    :func:`agents.ctde.snapshot_standardisation`. Deterministic for a config.
    """
    from agents.ctde import snapshot_standardisation
    from flockenv.env.flock import FlockParallelEnv

    # Identical flocks (e.g. 38 of 27 birds) reset to identical observations: compute
    # each distinct config's rows once and pool them once per flock.
    by_config: dict[str, list[Any]] = {}
    rows = []
    for env_cfg in cfg.env_configs():
        key = json.dumps(env_cfg.to_dict(), sort_keys=True, default=str)
        if key not in by_config:
            env = FlockParallelEnv(env_cfg)
            by_config[key] = [env.reset_array(seed=seed)[0] for seed in STANDARDISATION_SEEDS]
        rows += by_config[key]
    return snapshot_standardisation(rows)
