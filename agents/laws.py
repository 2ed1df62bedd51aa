r"""Parametric speed-control laws: the search space of :mod:`agents.search`.

A law is a scalar force ``f(|v|)`` along the bird's own velocity
(``F_sc = f v_hat``, the env's action), a function of the bird's own speed only.
Both families are written in the bird's own reference units,
``u = |v_i| / v0_i``, so that one law works for any ``v0`` and for heterogeneous
flocks (``v0_spread > 0``); like the baselines, a law reads only the two
mandatory observation columns ``speed = u`` and ``ref_speed = v0_i / v0``.

================  ============================================================  ==================
family            force ``f_i`` (units of the paper's ``F_sc``)                  parameters
================  ============================================================  ==================
``poly``          ``sum_k c_k |v_i| (v0_i^2 - |v_i|^2)^k / v0_i^(2k)``           ``c_1 .. c_K``
``mlp``           ``v0_i * s * (W2 . tanh(W1 (u - 1) + b1) + b2)``               ``W1, b1, W2, b2``
================  ============================================================  ==================

``poly`` reaches the paper's laws exactly: ``c_1 = g`` is the quartic (``p = 2``)
law, which near ``v0`` is the linear law ``2 g (v0 - |v|)``; ``c_3 = 8 lam`` is
the marginal law (eq. 11); every ``c_k`` (``k >= 2``) alone is a marginal-like
(zero-slope) law. ``mlp`` is a one-hidden-layer tanh network of ``u - 1``
(``hidden`` units, output scale ``s``); it can take any smooth shape, linear and
marginal included, and is the family that does not presuppose the answer.

A law is saved as JSON (:func:`save_law`, :func:`load_law`)::

    {"format": "flockenv-law/1", "family": "poly", "v0": 1.0,
     "params": [...], "options": {...}, "meta": {...}}

``meta`` is free-form provenance (search config, reward, code version).

Example:
    >>> import numpy as np
    >>> law = PolynomialLaw([0.0, 0.0, 0.8])  # marginal, lam = 0.1
    >>> float(law.force(np.array([1.0]))[0])
    0.0
    >>> round(float(law.force(np.array([0.9]))[0]), 6)  # 8 lam v (v0^2 - v^2)^3
    0.004938
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from baselines.controllers import obs_speeds, stack_elementwise
from flockenv.io import write_atomic

LAW_FORMAT = "flockenv-law/1"


class SpeedLaw:
    """Base class: a force ``f(|v|; v0_i)``, callable as a batch policy on observations.

    Subclasses define :attr:`family`, :meth:`force`, :attr:`params` and
    :meth:`_options`.
    """

    family: str = ""

    def __init__(self, v0: float = 1.0) -> None:
        v0 = float(v0)
        if not math.isfinite(v0) or v0 <= 0:
            raise ValueError(f"v0={v0!r}: must be a finite number > 0")
        self.v0 = v0

    # -- the law
    def force(self, speed: np.ndarray, v0_i: np.ndarray | float | None = None) -> np.ndarray:
        """Force ``f`` at speeds ``|v|`` (any shape) and references ``v0_i`` (default ``v0``)."""
        raise NotImplementedError

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Batch policy: observations ``(N, k)`` to forces ``(N, 1)`` float64."""
        speed, v0_i = obs_speeds(obs, self.v0)
        return self.force(speed, v0_i)[:, None]

    # -- parameters and I/O
    @property
    def params(self) -> np.ndarray:
        """The flat parameter vector (what CMA-ES searches)."""
        raise NotImplementedError

    def _options(self) -> dict[str, Any]:
        return {}

    def to_dict(self, meta: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """JSON-ready description (see the module docstring)."""
        return {
            "format": LAW_FORMAT,
            "family": self.family,
            "v0": self.v0,
            "params": [float(x) for x in self.params],
            "options": self._options(),
            "meta": dict(meta or {}),
        }

    def __repr__(self) -> str:
        p = ", ".join(f"{x:.4g}" for x in self.params)
        return f"{type(self).__name__}([{p}], v0={self.v0:g})"


class PolynomialLaw(SpeedLaw):
    r"""``f = sum_{k=1..K} c_k |v| (v0^2 - |v|^2)^k / v0^{2k}``.

    Args:
        coeffs: ``c_1 .. c_K`` (1/time), ``K >= 1``.
        v0: nominal reference speed of the env.
    """

    family = "poly"

    def __init__(self, coeffs: Sequence[float], v0: float = 1.0) -> None:
        super().__init__(v0)
        c = np.asarray(coeffs, dtype=np.float64).ravel()
        if c.size < 1 or not np.all(np.isfinite(c)):
            raise ValueError(f"coeffs={list(coeffs)!r}: need >= 1 finite coefficient")
        self.coeffs = c

    @property
    def params(self) -> np.ndarray:
        """``c_1 .. c_K``."""
        return self.coeffs.copy()

    def force(self, speed: np.ndarray, v0_i: np.ndarray | float | None = None) -> np.ndarray:
        """Eq. in the class docstring, evaluated by Horner's rule in ``w = 1 - u^2``."""
        v = np.asarray(speed, dtype=np.float64)
        ref = self.v0 if v0_i is None else np.asarray(v0_i, dtype=np.float64)
        return _poly_law(v, ref, *self.coeffs)

    def stack_key(self) -> Any:
        """Lock-step stacking key (:func:`flockenv.rollout.stack_key`): degree and ``v0``."""
        return (type(self), self.coeffs.size, self.v0)

    def stack_forces(
        self, policies: Sequence[PolynomialLaw], obs: Sequence[np.ndarray]
    ) -> list[np.ndarray]:
        """Forces of several laws of this degree and ``v0`` in one pass, bitwise each's own."""
        return stack_elementwise(_poly_law, self.v0, obs, [p.coeffs for p in policies])


def _poly_law(v: np.ndarray, ref: Any, *coeffs: Any) -> np.ndarray:
    # PolynomialLaw's force by Horner's rule in w = 1 - u^2; a coefficient is a number or
    # one value per bird (stack_elementwise), with the same arithmetic either way.
    w = 1.0 - (v / ref) ** 2
    acc = np.zeros_like(w)
    for c in coeffs[::-1]:
        acc = (acc + c) * w
    return acc * v


class MLPLaw(SpeedLaw):
    r"""``f = v0_i * scale * (W2 . tanh(W1 (u - 1) + b1) + b2)``, ``u = |v| / v0_i``.

    Parameters are packed as ``[W1 (H), b1 (H), W2 (H), b2 (1)]``, ``3 H + 1`` numbers.

    Args:
        params: flat parameter vector of length ``3 * hidden + 1``.
        hidden: hidden units ``H``.
        scale: output scale (1/time): keeps the search's parameters of order one.
        v0: nominal reference speed of the env.
    """

    family = "mlp"

    def __init__(
        self, params: Sequence[float], hidden: int = 8, scale: float = 0.1, v0: float = 1.0
    ) -> None:
        super().__init__(v0)
        hidden = int(hidden)
        if hidden < 1:
            raise ValueError(f"hidden={hidden}: must be >= 1")
        p = np.asarray(params, dtype=np.float64).ravel()
        if p.size != 3 * hidden + 1 or not np.all(np.isfinite(p)):
            raise ValueError(
                f"params: expected {3 * hidden + 1} finite numbers for hidden={hidden}, "
                f"got {p.size}"
            )
        if not math.isfinite(scale) or scale <= 0:
            raise ValueError(f"scale={scale!r}: must be a finite number > 0")
        self.hidden, self.scale, self._p = hidden, float(scale), p

    @staticmethod
    def n_params(hidden: int) -> int:
        """Length of the parameter vector for ``hidden`` units."""
        return 3 * int(hidden) + 1

    @property
    def params(self) -> np.ndarray:
        """``[W1, b1, W2, b2]``."""
        return self._p.copy()

    def _options(self) -> dict[str, Any]:
        return {"hidden": self.hidden, "scale": self.scale}

    def force(self, speed: np.ndarray, v0_i: np.ndarray | float | None = None) -> np.ndarray:
        """Eq. in the class docstring."""
        v = np.asarray(speed, dtype=np.float64)
        ref = self.v0 if v0_i is None else np.asarray(v0_i, dtype=np.float64)
        h = self.hidden
        w1, b1, w2, b2 = self._p[:h], self._p[h : 2 * h], self._p[2 * h : 3 * h], self._p[3 * h]
        x = (v / ref - 1.0)[..., None]
        out = np.tanh(x * w1 + b1) @ w2 + b2
        return ref * self.scale * out


FAMILIES = {"poly": PolynomialLaw, "mlp": MLPLaw}


def law_from_dict(data: Mapping[str, Any]) -> SpeedLaw:
    """Rebuild a law from :meth:`SpeedLaw.to_dict` output.

    Raises:
        ValueError: wrong format tag, unknown family or bad parameters.
    """
    if data.get("format") != LAW_FORMAT:
        raise ValueError(f"law: format={data.get('format')!r}, expected {LAW_FORMAT!r}")
    family = data.get("family")
    if family not in FAMILIES:
        raise ValueError(f"law: family={family!r}, must be one of {sorted(FAMILIES)}")
    options = dict(data.get("options") or {})
    return FAMILIES[family](data["params"], **options, v0=float(data.get("v0", 1.0)))


def make_law(family: str, params: Sequence[float], v0: float = 1.0, **options: Any) -> SpeedLaw:
    """Build a law of ``family`` (``"poly"`` or ``"mlp"``) from its parameter vector."""
    if family not in FAMILIES:
        raise ValueError(f"family={family!r}: must be one of {sorted(FAMILIES)}")
    return FAMILIES[family](params, **options, v0=v0)


def save_law(law: SpeedLaw, path: str | Path, meta: Mapping[str, Any] | None = None) -> Path:
    """Write ``law`` as JSON (atomically: a temporary file, then a rename)."""
    return write_atomic(path, json.dumps(law.to_dict(meta), indent=2) + "\n")


def load_law(path: str | Path) -> SpeedLaw:
    """Read a law written by :func:`save_law` (``meta`` is kept as ``law.meta``)."""
    data = json.loads(Path(path).read_text())
    law = law_from_dict(data)
    law.meta = dict(data.get("meta") or {})
    return law
