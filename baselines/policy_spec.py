r"""Policies beside the built-in controllers: what ``--policy`` / ``policies:`` / ``score`` take.

A *policy* maps the observations of every bird, ``(N, k)``, to their speed forces
``(N, 1)`` or ``(N,)`` (the env's action, in the units of the paper's ``F_sc``, speed per
time). :func:`parse_policy` accepts

===================================  =====================================================
spec                                 policy
===================================  =====================================================
``"package.module:name"``            an importable callable: the policy itself, or a
                                     *factory* (its first parameter is named ``env``)
                                     called with each run's env, returning the policy
``"runs/ppo/x"``, ``"x/model.zip"``  a PPO run folder (``model.zip``, ``run.json``) of
                                     ``flockenv train``
``"path/law.json"``                  a speed law of ``flockenv search-law``
``"runs/es/x"``                      an ES run folder of ``flockenv search-es``
                                     (``summary.json``): its best validated incumbent
``"baseline:linear:g=0.1"``          a built-in controller run as a policy (the policy
                                     path: burn-in, held force), to compare a learned
                                     law with the baselines through the same protocol
a Python callable (:func:`score`)    as ``module:name`` (a factory if its first
                                     parameter is named ``env``)
``{"policy": SPEC, ...}``            the same, with ``label``, ``env`` (arguments the
                                     policy needs, e.g. ``features``) and its own
                                     ``burn_in_time``
===================================  =====================================================

**Layering.** ``baselines`` sits below ``agents`` (``tests/test_layers.py``), so it never
imports it: saved policies (PPO runs, law files) are loaded by the loader named in
:data:`SAVED_POLICY_LOADERS` (``"module:function"``, resolved when such a policy is used,
by the same import path as a user's ``module:name``), or by one given to
:func:`register_policy_loader`. The loader ``agents.policies:load_policy`` returns the
policy, its label and the env arguments it was trained with (a PPO model must see its own
observation layout, ``substeps`` and ``a_max``).

Every policy is wrapped in :class:`CheckedPolicy`: a wrong shape or a non-finite force
raises :class:`PolicyError` naming the policy, before it reaches the env.
"""

from __future__ import annotations

import importlib
import inspect
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from baselines.controllers import controller_label, make_controller, parse_baseline
from flockenv.config import ConfigError
from flockenv.rollout import stack_key

#: Loaders of saved policies by kind, as ``"module:function"``: ``function(path, v0=v0)``
#: returns an object with the policy (``.policy`` or itself callable), optionally ``.label``
#: and ``.env_kwargs``. Named, not imported: ``agents`` is a layer above ``baselines``.
SAVED_POLICY_LOADERS: dict[str, str] = {
    "ppo": "agents.policies:load_policy",
    "law": "agents.policies:load_policy",
    "es": "agents.policies:load_policy",
}
_REGISTERED: dict[str, Callable[..., Any]] = {}

#: ``package.module:attribute`` (the attribute may be dotted: ``module:Class.method``).
_CALLABLE = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_][\w.]*$")
#: Keys of the mapping form of a policy entry.
ENTRY_KEYS = ("policy", "label", "env", "burn_in_time")
#: The forms a spec may take, for error messages.
SPEC_FORMS = (
    "a PPO run folder (with model.zip) or .zip, a law .json file, an ES run folder (with "
    "summary.json), baseline:NAME[:key=value,...], or an importable module:callable"
)


class PolicyError(ValueError):
    """A policy that cannot be used: an unknown spec, a bad output (shape, NaN)."""


def register_policy_loader(kind: str, loader: Callable[..., Any]) -> None:
    """Use ``loader(path, v0=v0)`` for saved policies of ``kind`` (``"ppo"``, ``"law"``, ``"es"``).

    It takes the place of :data:`SAVED_POLICY_LOADERS`'s entry in this process (worker
    processes of an evaluation use the named loader).
    """
    if kind not in SAVED_POLICY_LOADERS:
        raise ValueError(f"kind={kind!r}: must be one of {sorted(SAVED_POLICY_LOADERS)}")
    _REGISTERED[kind] = loader


@dataclass(frozen=True)
class PolicySpec:
    """One policy entry of an evaluation (picklable when ``source`` is).

    Attributes:
        source: the spec string (``module:name``, a PPO run folder or ``.zip``, a law
            ``.json``) or a Python callable.
        kind: ``"callable"`` (``module:name``), ``"object"`` (a Python callable),
            ``"baseline"`` (``baseline:NAME:...``), ``"ppo"``, ``"law"`` or ``"es"``.
        label: its name in the tables (unique among the evaluation's controllers).
        env: env arguments the policy's runs need (e.g. ``features``), over the
            evaluation's env; a PPO run's own (``run.json``) go on top.
        burn_in_time: its burn-in (time units) after the start snapshot; ``None``: the
            evaluation's (``thermalize.policy_time``).
    """

    source: Any
    kind: str
    label: str
    env: dict = field(default_factory=dict)
    burn_in_time: float | None = None

    @property
    def spec(self) -> str:
        """The spec as text (a Python callable: its qualified name)."""
        if isinstance(self.source, str):
            return self.source
        return _qualname(self.source)


def _qualname(obj: Any) -> str:
    mod = getattr(obj, "__module__", None) or type(obj).__module__
    name = getattr(obj, "__qualname__", None) or type(obj).__qualname__
    return f"{mod}:{name}"


def _ppo_dir(path: Path) -> bool:
    return path.is_dir() and any((path / n).is_file() for n in ("model.zip", "final_model.zip"))


def _es_dir(path: Path) -> bool:
    return path.is_dir() and (path / "summary.json").is_file()


def spec_kind(spec: str) -> str:
    """The kind of a spec string: ``"ppo"``, ``"law"``, ``"es"``, ``"baseline"`` or ``"callable"``.

    Raises:
        PolicyError: none of :data:`SPEC_FORMS` (a path that does not exist, a folder
            without ``model.zip`` or ``summary.json``, a file that is neither ``.zip`` nor
            ``.json``).
    """
    if spec.startswith("baseline:"):
        return "baseline"
    path = Path(spec).expanduser()
    if path.exists():
        if _ppo_dir(path) or (path.is_file() and path.suffix == ".zip"):
            return "ppo"
        if _es_dir(path):
            return "es"
        if path.is_file() and path.suffix == ".json":
            return "law"
        raise PolicyError(
            f"policy {spec!r}: {'a folder without model.zip' if path.is_dir() else 'a file'} "
            f"is not a policy; give {SPEC_FORMS}"
        )
    if _CALLABLE.match(spec):
        return "callable"
    raise PolicyError(f"policy {spec!r}: no such file, and not module:callable; give {SPEC_FORMS}")


def parse_policy(item: Any, where: str = "policies") -> PolicySpec:
    """A :class:`PolicySpec` from a spec string, a mapping (YAML) or a Python callable.

    Args:
        item: see the module docstring.
        where: the entry's name in error messages (``policies[0]``, ``--policy``).

    Raises:
        ConfigError: a malformed entry or an unknown spec (one line naming it and the
            forms that are accepted).
    """
    if isinstance(item, PolicySpec):
        return item
    label = env = burn = None
    src = item
    if isinstance(item, Mapping):
        extra = sorted(set(item) - set(ENTRY_KEYS))
        if extra or "policy" not in item:
            raise ConfigError(
                f"{where}: {dict(item)!r}: keys must be {list(ENTRY_KEYS)} with 'policy' "
                f"(unknown: {extra})"
            )
        src, label, env, burn = (item.get(k) for k in ENTRY_KEYS)
        if env is not None and not isinstance(env, Mapping):
            raise ConfigError(f"{where}: env={env!r}: must be a mapping of env arguments")
        if burn is not None and (
            isinstance(burn, bool)
            or not isinstance(burn, int | float)
            or not math.isfinite(burn)
            or burn < 0
        ):
            raise ConfigError(f"{where}: burn_in_time={burn!r}: must be a number >= 0 (time)")
    if isinstance(src, Path):
        src = str(src)
    if isinstance(src, str):
        try:
            kind = spec_kind(src)
        except PolicyError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        if kind == "callable":
            import_callable(src, where)  # fail now, not after the baselines ran
        if kind == "baseline":
            params = _baseline_params(src, where)
        default = {
            "callable": src,
            "ppo": f"ppo {_run_name(src)}",
            "law": f"law {Path(src).stem}",
            "es": f"es {Path(src).name}",
            "baseline": f"{controller_label(params)} (policy)" if kind == "baseline" else "",
        }
        label = label or default[kind]
    elif callable(src):
        kind = "object"
        label = label or getattr(src, "__name__", None) or type(src).__name__
    else:
        raise ConfigError(f"{where}: {src!r}: give {SPEC_FORMS} (or a Python callable)")
    return PolicySpec(src, kind, str(label), dict(env or {}), None if burn is None else float(burn))


def _baseline_params(spec: str, where: str) -> dict[str, Any]:
    # A built-in controller's parameters, checked now (name, keys, values).
    try:
        params = parse_baseline(spec)
        make_controller(params)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {spec!r}: {exc}") from None
    return params


def _baseline_factory(params: Mapping[str, Any]) -> Callable[[Any], Any]:
    def make(env: Any) -> Any:
        """The controller for this run's env (its ``v0``)."""
        return make_controller(params, env=env)

    return make


def _run_name(spec: str) -> str:
    path = Path(spec)
    return path.parent.name if path.suffix == ".zip" else path.name


def import_callable(spec: str, where: str = "policy") -> Any:
    """The object ``module:attr`` names (``attr`` may be dotted).

    Raises:
        ConfigError: the module cannot be imported, has no such attribute, or it is not
            callable (one line naming the spec).
    """
    mod_name, _, attr = spec.partition(":")
    try:
        obj: Any = importlib.import_module(mod_name)
    except ImportError as exc:
        raise ConfigError(
            f"{where}: {spec!r}: cannot import module {mod_name!r} ({type(exc).__name__}: "
            f"{exc}); give an importable module:callable"
        ) from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ConfigError(f"{where}: {spec!r}: module {mod_name!r} has no {attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise ConfigError(f"{where}: {spec!r}: {attr!r} is a {type(obj).__name__}, not callable")
    return obj


def is_factory(obj: Any) -> bool:
    """True when ``obj``'s first positional parameter is named ``env`` (a policy factory)."""
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return False
    kinds = (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    params = [p for p in sig.parameters.values() if p.kind in kinds]
    return bool(params) and params[0].name == "env"


class CheckedPolicy:
    """A policy whose every output is checked: ``(N,)`` or ``(N, 1)`` finite forces.

    Args:
        policy: observations ``(N, k)`` -> forces.
        label: its name in error messages.
    """

    def __init__(self, policy: Callable[[np.ndarray], Any], label: str) -> None:
        self.policy = policy
        self.label = label

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The policy's forces as float64, checked.

        Raises:
            PolicyError: a shape other than ``(N,)`` / ``(N, 1)`` or a non-finite force.
        """
        return self._checked(self.policy(obs), len(obs))

    def stack_key(self) -> Any:
        """The wrapped policy's lock-step stacking key (:func:`flockenv.rollout.stack_key`)."""
        key = stack_key(self.policy)
        return None if key is None else ("checked", key)

    def stack_forces(
        self, policies: Sequence[CheckedPolicy], obs: Sequence[np.ndarray]
    ) -> list[np.ndarray]:
        """The wrapped policies' stacked forces, each checked as :meth:`__call__` checks it."""
        outs = self.policy.stack_forces([p.policy for p in policies], obs)
        return [p._checked(a, len(o)) for p, a, o in zip(policies, outs, obs, strict=True)]

    def _checked(self, out: Any, n: int) -> np.ndarray:
        a = out
        if type(a) is not np.ndarray or a.dtype != np.float64:
            try:
                a = np.asarray(out, dtype=np.float64)
            except (TypeError, ValueError):
                raise PolicyError(
                    f"policy {self.label!r} returned {type(out).__name__}, not an array of forces"
                ) from None
        if a.shape != (n, 1) and a.shape != (n,):
            raise PolicyError(
                f"policy {self.label!r} returned shape {a.shape} for {n} birds; it must return "
                f"forces of shape ({n}, 1) or ({n},)"
            )
        if not np.isfinite(a).all():
            i = int(np.flatnonzero(~np.isfinite(a.reshape(n)))[0])
            raise PolicyError(
                f"policy {self.label!r} returned a non-finite force for bird {i} "
                f"({float(a.reshape(n)[i])}); it must return finite forces"
            )
        return a

    def check_env(self, env: Any) -> None:
        """The wrapped policy's ``check_env(env)``, if it has one (a baseline controller)."""
        check = getattr(self.policy, "check_env", None)
        if callable(check):
            check(env)

    def __repr__(self) -> str:
        return f"CheckedPolicy({self.label!r})"


@dataclass
class ResolvedPolicy:
    """A policy ready for runs: its env arguments and how to make it for one env.

    Attributes:
        label: its name in the tables.
        kind: as :attr:`PolicySpec.kind`.
        env_kwargs: env arguments its runs need (the spec's ``env``, then a saved
            policy's own, e.g. a PPO run's ``features``, ``substeps``, ``a_max``).
        target: the policy, or the factory to call with each run's env.
        factory: whether ``target`` is a factory.
    """

    label: str
    kind: str
    env_kwargs: dict[str, Any]
    target: Any
    factory: bool = False

    def make(self, env: Any) -> CheckedPolicy:
        """The checked policy of one run (a factory is called with ``env``).

        Raises:
            PolicyError: the factory did not return a callable.
        """
        pol = self.target
        if self.factory:
            pol = self.target(env)
            if not callable(pol):
                raise PolicyError(
                    f"policy {self.label!r}: the factory returned a {type(pol).__name__}, not a "
                    "callable obs (N, k) -> forces (N, 1)"
                )
        return CheckedPolicy(pol, self.label)


def _saved_loader(kind: str) -> Callable[..., Any]:
    if kind in _REGISTERED:
        return _REGISTERED[kind]
    name = SAVED_POLICY_LOADERS[kind]
    try:
        return import_callable(name, f"the {kind} loader")
    except ConfigError as exc:
        raise PolicyError(
            f"{exc} (loading a {kind} policy needs flockenv's agents package; install "
            "flockenv with its train extra: pip install 'flockenv[train]')"
        ) from None


def resolve_policy(spec: PolicySpec, v0: float) -> ResolvedPolicy:
    """Load ``spec`` (a saved policy through its loader; a ``module:name`` by import).

    Args:
        spec: the policy entry.
        v0: nominal reference speed of the env it drives (a law file's forces scale
            with it).

    Raises:
        PolicyError: the policy cannot be loaded (the message names it).
    """
    env = dict(spec.env)
    if spec.kind == "baseline":
        factory = _baseline_factory(parse_baseline(spec.source))
        return ResolvedPolicy(spec.label, spec.kind, env, factory, factory=True)
    if spec.kind in ("callable", "object"):
        try:
            obj = import_callable(spec.source) if spec.kind == "callable" else spec.source
        except ConfigError as exc:
            raise PolicyError(str(exc)) from None
        return ResolvedPolicy(spec.label, spec.kind, env, obj, is_factory(obj))
    loader = _saved_loader(spec.kind)
    try:
        loaded = loader(spec.source, v0=v0)
    except (OSError, ValueError) as exc:
        raise PolicyError(f"policy {spec.label!r} ({spec.source}): {exc}") from None
    target = loaded if callable(loaded) else getattr(loaded, "policy", None)
    if not callable(target):
        raise PolicyError(f"policy {spec.label!r}: the {spec.kind} loader returned no policy")
    # The saved policy's own env arguments (its observation layout) win over the spec's.
    env.update(dict(getattr(loaded, "env_kwargs", {}) or {}))
    return ResolvedPolicy(spec.label, spec.kind, env, target)


__all__ = [
    "ENTRY_KEYS",
    "SAVED_POLICY_LOADERS",
    "CheckedPolicy",
    "PolicyError",
    "PolicySpec",
    "ResolvedPolicy",
    "import_callable",
    "is_factory",
    "parse_policy",
    "register_policy_loader",
    "resolve_policy",
    "spec_kind",
]
