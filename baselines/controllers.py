r"""The paper's speed-control laws as policies of the flock environment.

Each controller maps a batch of observations ``(N, k)`` (the layout of
:mod:`flockenv.env.spaces`) to speed forces ``(N, 1)`` along each bird's
velocity, in the units of the paper's ``F_sc``. They read only the two
documented columns every observation starts with:

* column 0, ``speed``: ``u_i = |v_i| / v0_i``;
* column 1, ``ref_speed``: ``r_i = v0_i / v0``,

so with the nominal ``v0`` given to the constructor a controller knows each
bird's own reference ``v0_i = v0 r_i`` and speed ``|v_i| = u_i v0_i``:
heterogeneous flocks (``v0_spread > 0``) work unchanged.

=================  ==============================================  =========================
controller         force ``f_i`` (``F_sc = f_i v_hat_i``)           potential ``V(v)``
=================  ==============================================  =========================
linear (eq. 4)     ``2 g (v0_i - |v_i|)``                          ``g (|v| - v0)^2``
marginal (eq. 11)  ``8 lam |v_i| (v0_i^2 - |v_i|^2)^3 / v0_i^6``   ``lam (v.v - v0^2)^4 / v0^6``
quartic (p = 2)    ``g |v_i| (v0_i^2 - |v_i|^2) / v0_i^2``         ``g (v.v - v0^2)^2 / (4 v0^2)``
zero               ``0``                                           none
=================  ==============================================  =========================

Driven through the env with ``substeps=1`` they reproduce the engine's built-in
laws (``SimConfig(control=...)``); for the linear law with ``v0 = 1`` and
``obs_dtype="float64"`` bit for bit (tests/baselines).

Example:
    >>> import numpy as np
    >>> obs = np.array([[1.1, 1.0], [0.9, 1.0]])
    >>> LinearController(g=0.5)(obs).ravel().round(6).tolist()
    [-0.1, 0.1]
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np

SPEED_COL = 0  # ``speed`` = |v_i| / v0_i (flockenv.env.spaces.MANDATORY_FEATURES)
REF_COL = 1  # ``ref_speed`` = v0_i / v0


class Policy(Protocol):
    """A batch policy: ``(N, k)`` observations to ``(N, 1)`` actions."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:  # pragma: no cover - protocol
        """Actions for every bird."""
        ...


def obs_speeds(obs: np.ndarray, v0: float) -> tuple[np.ndarray, np.ndarray]:
    """``(|v_i|, v0_i)`` of every bird from observations ``(N, k)`` and the nominal ``v0``.

    Raises:
        ValueError: ``obs`` is not ``(N, k)`` with ``k >= 2``.
    """
    o = np.asarray(obs)
    if o.ndim != 2 or o.shape[1] < 2:
        raise ValueError(f"obs: expected shape (N, k) with k >= 2, got {o.shape}")
    o = o.astype(np.float64, copy=False)
    v0_i = v0 * o[:, REF_COL]
    return o[:, SPEED_COL] * v0_i, v0_i


def _check(name: str, value: float, positive: bool = False) -> float:
    v = float(value)
    if not np.isfinite(v) or v < 0 or (positive and v == 0):
        raise ValueError(
            f"{name}={value!r}: must be a finite number {'> 0' if positive else '>= 0'}"
        )
    return v


class LinearController:
    r"""Linear speed control (paper eq. 4): :math:`f_i = 2 g (v_{0,i} - |v_i|)`.

    Args:
        g: stiffness (1/time).
        v0: nominal reference speed of the env (length/time).
    """

    name = "linear"

    def __init__(self, g: float, v0: float = 1.0) -> None:
        self.g = _check("g", g)
        self.v0 = _check("v0", v0, positive=True)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Forces ``(N, 1)`` float64."""
        speed, v0_i = obs_speeds(obs, self.v0)
        # Same operation order as the engine's kernel: 2 g (v0 - |v|).
        return (2.0 * self.g * (v0_i - speed))[:, None]

    def __repr__(self) -> str:
        return f"LinearController(g={self.g:g}, v0={self.v0:g})"


class MarginalController:
    r"""Marginal speed control (eq. 11).

    :math:`f_i = 8\lambda |v_i| (v_{0,i}^2 - |v_i|^2)^3 / v_{0,i}^6`.

    Args:
        lam: amplitude (1/time).
        v0: nominal reference speed.
    """

    name = "marginal"

    def __init__(self, lam: float, v0: float = 1.0) -> None:
        self.lam = _check("lam", lam)
        self.v0 = _check("v0", v0, positive=True)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Forces ``(N, 1)`` float64."""
        speed, v0_i = obs_speeds(obs, self.v0)
        v02 = v0_i * v0_i
        d = v02 - speed * speed
        return (8.0 * self.lam / (v02 * v02 * v02) * d * d * d * speed)[:, None]

    def __repr__(self) -> str:
        return f"MarginalController(lam={self.lam:g}, v0={self.v0:g})"


class QuarticController:
    r"""Quartic (``p = 2``, O(n)) control: :math:`f_i = g |v_i| (v_{0,i}^2 - |v_i|^2) / v_{0,i}^2`.

    Normalised like the engine's ``control="quartic"``, so that near ``v0`` it is
    the linear law with the same ``g`` to leading order (the paper's argument
    that ``p = 2`` is not marginal).

    Args:
        g: stiffness (1/time).
        v0: nominal reference speed.
    """

    name = "quartic"

    def __init__(self, g: float, v0: float = 1.0) -> None:
        self.g = _check("g", g)
        self.v0 = _check("v0", v0, positive=True)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Forces ``(N, 1)`` float64."""
        speed, v0_i = obs_speeds(obs, self.v0)
        v02 = v0_i * v0_i
        return (self.g / v02 * (v02 - speed * speed) * speed)[:, None]

    def __repr__(self) -> str:
        return f"QuarticController(g={self.g:g}, v0={self.v0:g})"


class ZeroController:
    """No speed control (``f_i = 0``): speeds are set by alignment and noise alone."""

    name = "zero"

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Zero forces ``(N, 1)`` float64."""
        return np.zeros((np.shape(obs)[0], 1))

    def __repr__(self) -> str:
        return "ZeroController()"


CONTROLLERS = {
    "linear": LinearController,
    "marginal": MarginalController,
    "quartic": QuarticController,
    "zero": ZeroController,
}


def make_controller(spec: Mapping[str, Any], v0: float = 1.0) -> Policy:
    """Build a controller from ``{"name": ..., **params}`` (e.g. YAML).

    Args:
        spec: ``{"name": "linear", "g": 0.01}``, ``{"name": "marginal", "lam": 0.1}``,
            ``{"name": "quartic", "g": 0.1}`` or ``{"name": "zero"}``.
        v0: nominal reference speed of the env.

    Raises:
        ValueError: unknown name or parameter.
    """
    spec = dict(spec)
    name = spec.pop("name", None)
    if name not in CONTROLLERS:
        raise ValueError(f"controller name={name!r}: must be one of {sorted(CONTROLLERS)}")
    allowed = {"linear": {"g"}, "marginal": {"lam"}, "quartic": {"g"}, "zero": set()}[name]
    extra = sorted(set(spec) - allowed)
    if extra:
        raise ValueError(
            f"controller {name!r}: unknown parameter(s) {extra}; allowed {sorted(allowed)}"
        )
    missing = sorted(allowed - set(spec))
    if missing:
        raise ValueError(f"controller {name!r}: missing parameter(s) {missing}")
    if name == "zero":
        return ZeroController()
    return CONTROLLERS[name](**{k: float(v) for k, v in spec.items()}, v0=v0)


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
