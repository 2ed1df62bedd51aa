r"""The paper's speed-control laws as policies of the flock environment.

Each controller maps a batch of observations ``(N, k)`` (the layout of
:mod:`flockenv.env.spaces`) to speed forces ``(N, 1)`` along each bird's
velocity, in the units of the paper's ``F_sc`` (speed per time). They read only
the two documented columns every observation starts with:

* column 0, ``speed``: ``u_i = |v_i| / v0_i``;
* column 1, ``ref_speed``: ``r_i = v0_i / v0``,

so with the env's nominal ``v0`` a controller knows each bird's own reference
``v0_i = v0 r_i`` and speed ``|v_i| = u_i v0_i``: heterogeneous flocks
(``v0_spread > 0``) work unchanged.

=================  ==============================================  =========================
controller         force ``f_i`` (``F_sc = f_i v_hat_i``)           potential ``V(v)``
=================  ==============================================  =========================
linear (eq. 4)     ``2 g (v0_i - |v_i|)``                          ``g (|v| - v0)^2``
marginal (eq. 11)  ``8 lam |v_i| (v0_i^2 - |v_i|^2)^3 / v0_i^6``   ``lam (v.v - v0^2)^4 / v0^6``
quartic (p = 2)    ``g |v_i| (v0_i^2 - |v_i|^2) / v0_i^2``         ``g (v.v - v0^2)^2 / (4 v0^2)``
zero               ``0``                                           none
=================  ==============================================  =========================

**A controller acts for one nominal** ``v0``. The observations are dimensionless, so
they do not carry ``v0``: a controller built for ``v0 = 1`` (``flock_v0``) on the
``flock_v1`` task (``v0 = 0.1``) would read every speed 10 times too large and return
the wrong forces (the linear law ``-0.02`` instead of ``-0.002``). Build it from the
env, which reads ``env.config.v0``::

    controller = make_controller({"name": "linear", "g": 0.1}, env=env)
    controller = LinearController.for_env(env, g=0.1)  # the same

A controller records its ``v0`` (``controller.v0``; ``None`` for
:class:`ZeroController`, whose force is 0 at every ``v0``), and
:func:`check_controller` refuses a controller whose ``v0`` is not the env's.
:func:`flockenv.rollout.run_episode` and :func:`~flockenv.rollout.run_episodes_batched`
run that check (through :meth:`SpeedController.check_env`) before the first step.
Without ``env`` (or ``v0``) the constructors and :func:`make_controller` keep their
default ``v0 = 1.0``, ``flock_v0``'s value.

Driven through the env with ``substeps=1`` they reproduce the engine's built-in
laws (``SimConfig(control=...)``); for the linear law with ``v0 = 1`` and
``obs_dtype="float64"`` bit for bit (tests/baselines).

Example:
    >>> import numpy as np
    >>> obs = np.array([[1.1, 1.0], [0.9, 1.0]])
    >>> LinearController(g=0.5)(obs).ravel().round(6).tolist()
    [-0.1, 0.1]
    >>> from flockenv import flock_v1
    >>> env = flock_v1.parallel_env(box=(3, 3, 3), features=[])
    >>> ctl = make_controller({"name": "linear", "g": 0.1}, env=env)
    >>> ctl, ctl(np.array([[1.1, 1.0]])).ravel().round(6).tolist()
    (LinearController(g=0.1, v0=0.1), [-0.002])
    >>> check_controller(LinearController(g=0.1), env)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: controller LinearController(g=0.1, v0=1) acts for v0 = 1 but the env has v0 = 0.1...
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar, Protocol, TypeVar

import numpy as np

from flockenv.env.config import FlockEnvConfig

SPEED_COL = 0  # ``speed`` = |v_i| / v0_i (flockenv.env.spaces.MANDATORY_FEATURES)
REF_COL = 1  # ``ref_speed`` = v0_i / v0

#: ``v0`` without ``env`` or ``v0``: ``flock_v0``'s nominal reference speed.
DEFAULT_V0 = 1.0


class Policy(Protocol):
    """A batch policy: ``(N, k)`` observations to ``(N, 1)`` actions."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:  # pragma: no cover - protocol
        """Actions for every bird."""
        ...


def obs_speeds(obs: np.ndarray, v0: float) -> tuple[np.ndarray, np.ndarray]:
    """``(|v_i|, v0_i)`` of every bird from observations ``(N, k)`` and the nominal ``v0``.

    ``v0_i = v0 * obs[:, 1]`` and ``|v_i| = obs[:, 0] * v0_i`` (length/time).

    Raises:
        ValueError: ``obs`` is not ``(N, k)`` with ``k >= 2``.
    """
    o = np.asarray(obs)
    if o.ndim != 2 or o.shape[1] < 2:
        raise ValueError(f"obs: expected shape (N, k) with k >= 2, got {o.shape}")
    o = o.astype(np.float64, copy=False)
    v0_i = v0 * o[:, REF_COL]
    return o[:, SPEED_COL] * v0_i, v0_i


def stack_elementwise(
    law: Callable[..., np.ndarray],
    v0: float,
    obs: Sequence[np.ndarray],
    params: Sequence[Sequence[float]],
) -> list[np.ndarray]:
    """An elementwise speed law of several policies over their flocks, in one evaluation.

    Flock ``b`` has observations ``obs[b]`` and parameters ``params[b]``; the flocks'
    speeds are concatenated and every parameter is repeated once per bird, so each bird
    gets the same operations on the same values as in its own policy's call: the forces
    are bitwise those of the calls one by one (what :func:`flockenv.rollout.stack_key`
    requires).

    Args:
        law: ``law(speed, v0_i, *values) -> forces``, elementwise in the birds.
        v0: the policies' common nominal reference speed.
        obs: per flock, observations ``(N_b, k)``.
        params: per flock, the law's parameter values.

    Returns:
        Per flock, forces ``(N_b, 1)`` float64.
    """
    sizes = [int(np.shape(o)[0]) for o in obs]
    speed, v0_i = obs_speeds(np.concatenate(obs), v0)
    per_bird = np.repeat(np.asarray(params, dtype=np.float64).reshape(len(sizes), -1), sizes, 0)
    f = law(speed, v0_i, *per_bird.T)
    return np.split(f[:, None], np.cumsum(sizes)[:-1])


def env_v0(env: Any) -> float:
    """The nominal reference speed ``v0`` (length/time) of an env or env config.

    Args:
        env: a :class:`~flockenv.env.flock.FlockParallelEnv` (``flock_v0`` or
            ``flock_v1``'s ``parallel_env``), a PettingZoo wrapper of it or its AEC
            form (``flock_v1.env()``: read through ``.unwrapped``), or a
            :class:`~flockenv.env.config.FlockEnvConfig`.

    Raises:
        TypeError: ``env`` is none of these (it has no ``config`` of type
            ``FlockEnvConfig``, nor has its ``unwrapped``).
    """
    if isinstance(env, FlockEnvConfig):
        return float(env.v0)
    for obj in (env, getattr(env, "unwrapped", None)):
        cfg = getattr(obj, "config", None)
        if isinstance(cfg, FlockEnvConfig):
            return float(cfg.v0)
    raise TypeError(
        f"env: expected a flock env (flock_v1.parallel_env(...), flock_v1.env(...)) or a "
        f"FlockEnvConfig, got {type(env).__name__}; pass v0=<the env's v0> instead"
    )


def _check(name: str, value: float, positive: bool = False) -> float:
    v = float(value)
    if not np.isfinite(v) or v < 0 or (positive and v == 0):
        raise ValueError(
            f"{name}={value!r}: must be a finite number {'> 0' if positive else '>= 0'}"
        )
    return v


_C = TypeVar("_C", bound="SpeedController")


class SpeedController:
    """Base of the baseline controllers: a speed law for one nominal ``v0``.

    Attributes:
        name: the law's name in a spec (``{"name": name, **params}``).
        params: the names of the law's parameters (the spec's other keys).
        v0: the nominal reference speed (length/time) the controller acts for;
            ``None``: every ``v0`` (the law does not depend on it).
    """

    name: ClassVar[str] = ""
    params: ClassVar[tuple[str, ...]] = ()
    v0: float | None = None

    @classmethod
    def for_env(cls: type[_C], env: Any, **params: float) -> _C:
        """The controller with parameters ``params`` acting for ``env``'s ``v0``.

        Args:
            env: an env or env config (see :func:`env_v0`).
            **params: the law's parameters (``g`` or ``lam``; none for ``zero``).

        Raises:
            TypeError: ``env`` is not a flock env or config, or a parameter is unknown.
            ValueError: a parameter is out of range.
        """
        return cls(**params, v0=env_v0(env))

    def check_env(self, env: Any) -> None:
        """:func:`check_controller` of this controller: refuse an env of another ``v0``."""
        check_controller(self, env)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Forces ``(N, 1)`` float64 for observations ``(N, k)``."""
        speed, v0_i = obs_speeds(obs, self.v0)
        return self.law(speed, v0_i, *(getattr(self, p) for p in self.params))[:, None]

    @staticmethod
    def law(speed: np.ndarray, v0_i: np.ndarray, *values: Any) -> np.ndarray:  # pragma: no cover
        """Forces at speeds ``|v_i|`` and references ``v0_i``, parameters in ``params`` order.

        Elementwise in the birds; a parameter is a number or an array of one value per
        bird (what :meth:`stack_forces` passes), with the same arithmetic either way.
        """
        raise NotImplementedError

    def stack_key(self) -> Any:
        """Lock-step stacking key (:func:`flockenv.rollout.stack_key`): law and ``v0``.

        ``None`` (no stacking) for a subclass that defines its own ``__call__`` but no
        :meth:`law`, or overrides ``__call__`` without :meth:`stack_forces`: its forces
        cannot be assumed to be the law's.
        """
        cls = type(self)
        own_stack = cls.stack_forces is not SpeedController.stack_forces
        if cls.__call__ is not SpeedController.__call__ and not own_stack:
            return None
        if cls.law is SpeedController.law and not own_stack:
            return None
        return (cls, self.v0)

    def stack_forces(
        self, policies: Sequence[SpeedController], obs: Sequence[np.ndarray]
    ) -> list[np.ndarray]:
        """Forces of several controllers of this law and ``v0`` in one pass, bitwise each's own."""
        params = [[float(getattr(c, p)) for p in self.params] for c in policies]
        return stack_elementwise(self.law, self.v0, obs, params)


class LinearController(SpeedController):
    r"""Linear speed control (paper eq. 4): :math:`f_i = 2 g (v_{0,i} - |v_i|)`.

    Args:
        g: stiffness (1/time).
        v0: nominal reference speed of the env (length/time); default 1 (``flock_v0``).
            Use :meth:`for_env` or ``make_controller(spec, env=env)`` for another env.
    """

    name = "linear"
    params = ("g",)

    def __init__(self, g: float, v0: float = DEFAULT_V0) -> None:
        self.g = _check("g", g)
        self.v0 = _check("v0", v0, positive=True)

    @staticmethod
    def law(speed: np.ndarray, v0_i: np.ndarray, g: Any) -> np.ndarray:
        """``2 g (v0_i - |v_i|)``, in the engine kernel's operation order."""
        return 2.0 * g * (v0_i - speed)

    def __repr__(self) -> str:
        return f"LinearController(g={self.g:g}, v0={self.v0:g})"


class MarginalController(SpeedController):
    r"""Marginal speed control (eq. 11).

    :math:`f_i = 8\lambda |v_i| (v_{0,i}^2 - |v_i|^2)^3 / v_{0,i}^6`.

    Args:
        lam: amplitude (1/time).
        v0: nominal reference speed of the env (length/time); default 1 (``flock_v0``).
            Use :meth:`for_env` or ``make_controller(spec, env=env)`` for another env.
    """

    name = "marginal"
    params = ("lam",)

    def __init__(self, lam: float, v0: float = DEFAULT_V0) -> None:
        self.lam = _check("lam", lam)
        self.v0 = _check("v0", v0, positive=True)

    @staticmethod
    def law(speed: np.ndarray, v0_i: np.ndarray, lam: Any) -> np.ndarray:
        """``8 lam |v_i| (v0_i^2 - |v_i|^2)^3 / v0_i^6``."""
        v02 = v0_i * v0_i
        d = v02 - speed * speed
        return 8.0 * lam / (v02 * v02 * v02) * d * d * d * speed

    def __repr__(self) -> str:
        return f"MarginalController(lam={self.lam:g}, v0={self.v0:g})"


class QuarticController(SpeedController):
    r"""Quartic (``p = 2``, O(n)) control: :math:`f_i = g |v_i| (v_{0,i}^2 - |v_i|^2) / v_{0,i}^2`.

    Normalised like the engine's ``control="quartic"``, so that near ``v0`` it is
    the linear law with the same ``g`` to leading order (the paper's argument
    that ``p = 2`` is not marginal).

    Args:
        g: stiffness (1/time).
        v0: nominal reference speed of the env (length/time); default 1 (``flock_v0``).
            Use :meth:`for_env` or ``make_controller(spec, env=env)`` for another env.
    """

    name = "quartic"
    params = ("g",)

    def __init__(self, g: float, v0: float = DEFAULT_V0) -> None:
        self.g = _check("g", g)
        self.v0 = _check("v0", v0, positive=True)

    @staticmethod
    def law(speed: np.ndarray, v0_i: np.ndarray, g: Any) -> np.ndarray:
        """``g |v_i| (v0_i^2 - |v_i|^2) / v0_i^2``."""
        v02 = v0_i * v0_i
        return g / v02 * (v02 - speed * speed) * speed

    def __repr__(self) -> str:
        return f"QuarticController(g={self.g:g}, v0={self.v0:g})"


class ZeroController(SpeedController):
    """No speed control (``f_i = 0``): speeds are set by alignment and noise alone.

    Its force does not depend on ``v0``, so it acts for every env (``v0 = None``).
    """

    name = "zero"

    @classmethod
    def for_env(cls, env: Any, **params: float) -> ZeroController:
        """``ZeroController()``; ``env`` is only checked to be a flock env (:func:`env_v0`)."""
        env_v0(env)
        return cls(**params)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Zero forces ``(N, 1)`` float64."""
        return np.zeros((np.shape(obs)[0], 1))

    def stack_forces(
        self, policies: Sequence[SpeedController], obs: Sequence[np.ndarray]
    ) -> list[np.ndarray]:
        """Zero forces for every flock."""
        return [np.zeros((np.shape(o)[0], 1)) for o in obs]

    def __repr__(self) -> str:
        return "ZeroController()"


CONTROLLERS: dict[str, type[SpeedController]] = {
    "linear": LinearController,
    "marginal": MarginalController,
    "quartic": QuarticController,
    "zero": ZeroController,
}


def _acts_for(controller: Any) -> float | None:
    # The v0 a policy acts for: its own ``v0`` (baselines, agents.laws), else that of the
    # policy it wraps (agents.policies.LoadedPolicy.policy); None: any v0 / cannot tell.
    for obj in (controller, getattr(controller, "policy", None)):
        v0 = getattr(obj, "v0", None)
        if isinstance(v0, int | float) and not isinstance(v0, bool):
            return float(v0)
    return None


def check_controller(controller: Any, env: Any) -> None:
    """Refuse a controller that acts for another nominal ``v0`` than ``env``.

    A controller reads speeds from dimensionless observations through its own ``v0``
    (:func:`obs_speeds`: ``|v_i| = u_i r_i v0``), so on an env of another ``v0`` its
    forces are those of a flock ``v0_ctrl / v0_env`` times faster. Policies without a
    ``v0`` (:class:`ZeroController`, PPO models, plain functions) pass.

    Args:
        controller: a baseline controller, a law of :mod:`agents.laws`, a
            :class:`agents.policies.LoadedPolicy` (its ``policy`` is checked), or any
            policy (with a ``v0`` attribute it is checked, without it passes).
        env: the env it is to drive, or its config (see :func:`env_v0`).

    Raises:
        ValueError: the two ``v0`` differ (relative tolerance ``1e-12``); the message
            names both values and the fix.
        TypeError: ``env`` is not a flock env or config.
    """
    target = env_v0(env)
    v0 = _acts_for(controller)
    if v0 is None or math.isclose(v0, target, rel_tol=1e-12, abs_tol=0.0):
        return
    inner = getattr(controller, "policy", controller)
    if isinstance(controller, SpeedController) or isinstance(inner, SpeedController):
        fix = "build it with make_controller(spec, env=env)"
    else:
        fix = f"build it with v0={target:g} (the env's config.v0)"
    raise ValueError(
        f"controller {controller!r} acts for v0 = {v0:g} but the env has v0 = {target:g}; {fix}"
    )


def parse_baseline(spec: str) -> dict[str, Any]:
    """``"baseline:linear:g=0.001"`` -> ``{"name": "linear", "g": 0.001}``.

    Raises:
        ValueError: not of the form ``baseline:NAME[:key=value[,key=value]]``.
    """
    parts = spec.split(":")
    if parts[0] != "baseline" or len(parts) not in (2, 3) or not parts[1]:
        raise ValueError(
            f"{spec!r}: expected 'baseline:NAME[:key=value,...]', e.g. 'baseline:linear:g=0.001'"
        )
    out: dict[str, Any] = {"name": parts[1]}
    if len(parts) == 3 and parts[2]:
        for item in parts[2].split(","):
            key, sep, value = item.partition("=")
            if not sep or not key:
                raise ValueError(f"{spec!r}: parameter {item!r} is not key=value")
            try:
                out[key.strip()] = float(value)
            except ValueError:
                raise ValueError(f"{spec!r}: parameter {key}={value!r} is not a number") from None
    return out


def make_controller(
    spec: Mapping[str, Any], v0: float | None = None, *, env: Any = None
) -> SpeedController:
    """Build a controller from ``{"name": ..., **params}`` (e.g. YAML) for an env.

    Args:
        spec: ``{"name": "linear", "g": 0.01}``, ``{"name": "marginal", "lam": 0.1}``,
            ``{"name": "quartic", "g": 0.1}`` or ``{"name": "zero"}``.
        v0: nominal reference speed the controller acts for (length/time). ``None``:
            ``env``'s, or :data:`DEFAULT_V0` ``= 1.0`` (``flock_v0``'s) without ``env``.
        env: the env the controller will drive, or its config (see :func:`env_v0`);
            the controller then acts for ``env.config.v0`` (``flock_v1``: 0.1). Prefer
            it to ``v0``: the default 1.0 is wrong for ``flock_v1``.

    Raises:
        ValueError: unknown name or parameter, or ``v0`` given with an ``env`` of another
            ``v0``.
        TypeError: ``env`` is not a flock env or config.

    Example:
        >>> make_controller({"name": "marginal", "lam": 0.1})
        MarginalController(lam=0.1, v0=1)
        >>> from flockenv import flock_v1
        >>> make_controller({"name": "marginal", "lam": 0.1}, env=flock_v1.config())
        MarginalController(lam=0.1, v0=0.1)
    """
    spec = dict(spec)
    name = spec.pop("name", None)
    if name not in CONTROLLERS:
        raise ValueError(f"controller name={name!r}: must be one of {sorted(CONTROLLERS)}")
    cls = CONTROLLERS[name]
    allowed = set(cls.params)
    extra = sorted(set(spec) - allowed)
    if extra:
        raise ValueError(
            f"controller {name!r}: unknown parameter(s) {extra}; allowed {sorted(allowed)}"
        )
    missing = sorted(allowed - set(spec))
    if missing:
        raise ValueError(f"controller {name!r}: missing parameter(s) {missing}")
    if env is not None:
        target = env_v0(env)
        if v0 is not None and not math.isclose(float(v0), target, rel_tol=1e-12, abs_tol=0.0):
            raise ValueError(
                f"make_controller: v0={v0:g} but the env has v0 = {target:g}; pass env=env "
                "alone (the controller then acts for the env's v0)"
            )
        v0 = target
    if v0 is None:
        v0 = DEFAULT_V0
    if name == "zero":
        return ZeroController()
    return cls(**{k: float(v) for k, v in spec.items()}, v0=v0)


def controller_label(spec: Mapping[str, Any]) -> str:
    """Short label: ``linear g=0.01``, ``marginal lam=0.1``, ``zero``."""
    name = spec["name"]
    params = " ".join(f"{k}={float(v):g}" for k, v in spec.items() if k != "name")
    return f"{name} {params}".strip()


def builtin_law(spec: Mapping[str, Any]) -> dict[str, Any]:
    """The engine law equivalent to ``spec`` (for warm starts): ``{"warm_start", g/lam}``."""
    name = spec["name"]
    if name == "zero":
        return {"warm_start": "zero"}
    if name == "marginal":
        return {"warm_start": "marginal", "warm_start_lam": float(spec["lam"])}
    return {"warm_start": name, "warm_start_g": float(spec["g"])}
