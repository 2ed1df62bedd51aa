r"""Reward terms of the flock environment: pure, vectorised functions of the state.

The reward of bird ``i`` after an env step is

.. math::

    r_i = \underbrace{w_\mathrm{corr}\,\frac{\xi}{L}
          - w_\mathrm{drift}\left(\frac{s - \bar v_0}{\bar v_0}\right)^2}_{\text{team reward}}
          - w_\mathrm{ind}\left(\frac{|\mathbf v_i| - v_{0,i}}{v_{0,i}}\right)^2

with ``s = (1/N) sum_i |v_i|`` the group mean speed at this step, ``v0_bar`` the
flock's mean reference speed (``v0`` for a homogeneous flock), ``xi`` the
eq. (17) correlation length of the speed fluctuations (refreshed every
``corr_every`` steps) and ``L`` the longest box side. All terms are
dimensionless.

Why these terms (the paper's two experimental traits):

* ``xi / L``: scale-free speed correlations mean ``xi`` grows with ``L``
  (``xi ~ L/9`` in starling flocks); a bounded correlation length gives
  ``xi / L -> 0`` in large flocks. Stiff linear control (``g = 1``) loses here.
* the drift penalty is charged at every step, so its episode mean is
  ``<(s_t - v0)^2> / v0^2 = (<s> - v0)^2 / v0^2 + Var(s) / v0^2``: it charges both the
  entropic drift of the mean speed (eq. 7) and the width of ``P(s)`` (eq. 6), both of
  which blow up in small flocks under weak linear control (``g = 1e-3``). A
  squared-mean penalty ``(<s> - v0)^2`` cannot separate marginal from linear
  control (reference NOTES).
"""

from __future__ import annotations

import numpy as np


def drift_penalty(s: float, v0: float) -> float:
    r"""Per-step group-speed penalty :math:`((s - v_0)/v_0)^2` (dimensionless).

    Args:
        s: group mean speed (length/time).
        v0: reference speed (length/time), > 0.

    Example:
        >>> drift_penalty(1.1, 1.0)  # doctest: +ELLIPSIS
        0.0100...
    """
    d = (s - v0) / v0
    return float(d * d)


def correlation_term(xi: float, length: float) -> float:
    """``xi / L`` (dimensionless); 0 when ``xi`` is undefined (no fluctuations yet)."""
    if not np.isfinite(xi):
        return 0.0
    return float(xi) / float(length)


def individual_penalty(speed: np.ndarray, v0: np.ndarray) -> np.ndarray:
    r"""Per-bird speed penalty :math:`((|v_i| - v_{0,i}) / v_{0,i})^2`, shape ``(N,)``."""
    d = (speed - v0) / v0
    return d * d


def team_reward(xi_over_l: float, drift: float, w_corr: float, w_drift: float) -> float:
    r"""Shared reward :math:`w_\mathrm{corr}\,\xi/L - w_\mathrm{drift}\,\mathrm{drift}`."""
    return float(w_corr * xi_over_l - w_drift * drift)
