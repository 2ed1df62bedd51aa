r"""The single place that defines the observation layout and the space bounds.

Every bird observes a float vector of ``k`` features. The first two columns are
always present (the baselines read them, so their position is fixed); the others
are chosen with the env's ``features`` argument, in the order given.
Each feature is one column (bird ``i``; neighbours ``j`` are those with ``n_ij = 1``):

================  ===================================================  ========================
feature           definition                                           bounds
================  ===================================================  ========================
``speed``         own speed over own reference, ``|v_i| / v0_i``       ``[0, speed_obs_max]``
``ref_speed``     own reference over the nominal one, ``v0_i / v0``    ``[0, 4]``
``nbr_speed``     neighbours' mean speed, ``mean_j |v_j| / v0_i``      ``[0, speed_obs_max]``
``speed_diff``    ``(|v_i| - mean_j |v_j|) / v0_i``                    ``±speed_obs_max``
``alignment``     cosine between ``v_i`` and ``sum_j v_j``             ``[-1, 1]``
``nbr_count``     ``min(n_i, 64) / 64`` with ``n_i = sum_j n_ij``      ``[0, 1]``
``mean_speed``    group mean speed ``s / v0`` (global)                 ``[0, speed_obs_max]``
``polarization``  ``Phi = |sum_i v_i / |v_i|| / N`` (global)           ``[0, 1]``
``time``          elapsed fraction ``cycle / max_cycles``              ``[0, 1]``
================  ===================================================  ========================

A bird without neighbours gets ``nbr_speed = 0``, ``speed_diff = speed`` and
``alignment = 0``. Values outside the bounds are clipped (only ``speed``-like
features can reach their bound, in runaway flights beyond ``speed_obs_max`` times
the reference speed; the ``ref_speed`` bound is only reached for
``v0_spread`` outliers above 4 v0).

Everything is dimensionless: speeds are in units of the bird's own ``v0_i`` (or of
the nominal ``v0`` for ``ref_speed`` and ``mean_speed``), so a controller written
for ``v0 = 1`` works for any ``v0`` and for heterogeneous flocks.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

#: Columns every observation starts with, in this order.
MANDATORY_FEATURES: tuple[str, ...] = ("speed", "ref_speed")

#: Optional features, in their canonical order (the env keeps the order it is given).
OPTIONAL_FEATURES: tuple[str, ...] = (
    "nbr_speed",
    "speed_diff",
    "alignment",
    "nbr_count",
    "mean_speed",
    "polarization",
    "time",
)

#: Features the env observes by default after the mandatory ones.
DEFAULT_FEATURES: tuple[str, ...] = ("nbr_speed", "alignment", "nbr_count")

#: Features that need the neighbour network (computed by :mod:`flockenv.env.features`).
LOCAL_FEATURES: frozenset[str] = frozenset({"nbr_speed", "speed_diff", "alignment", "nbr_count"})

#: Cap of the neighbour-count feature (``min(n_i, NBR_COUNT_CAP) / NBR_COUNT_CAP``).
NBR_COUNT_CAP = 64

#: Upper bound of the ``ref_speed`` feature.
REF_SPEED_MAX = 4.0


def _bounds(name: str, speed_max: float) -> tuple[float, float]:
    if name in ("speed", "nbr_speed", "mean_speed"):
        return 0.0, speed_max
    if name == "speed_diff":
        return -speed_max, speed_max
    if name == "ref_speed":
        return 0.0, REF_SPEED_MAX
    if name == "alignment":
        return -1.0, 1.0
    return 0.0, 1.0  # nbr_count, polarization, time


@dataclass(frozen=True)
class ObservationLayout:
    """Column layout of the per-bird observation vector.

    Attributes:
        features: feature names, one column each; starts with
            :data:`MANDATORY_FEATURES`.
        speed_obs_max: clip bound of the speed-like features (units of ``v0_i``).
        dtype: numpy dtype of the observations.

    Example:
        >>> layout = ObservationLayout.build(("alignment",))
        >>> layout.features
        ('speed', 'ref_speed', 'alignment')
        >>> layout.index("alignment"), layout.size
        (2, 3)
    """

    features: tuple[str, ...]
    speed_obs_max: float = 4.0
    dtype: str = "float32"

    @classmethod
    def build(
        cls,
        optional: Sequence[str] = DEFAULT_FEATURES,
        speed_obs_max: float = 4.0,
        dtype: str = "float32",
    ) -> ObservationLayout:
        """Layout with the mandatory columns followed by ``optional`` (validated).

        Args:
            optional: names from :data:`OPTIONAL_FEATURES`, no repeats; the
                mandatory names may be listed too and are then ignored.
            speed_obs_max: clip bound of the speed-like features, > 1.
            dtype: ``"float32"`` (default, for learning) or ``"float64"`` (exact
                replays, e.g. the baseline-equivalence test).

        Returns:
            The layout.

        Raises:
            ValueError: unknown or repeated feature, bad bound or dtype.
        """
        if isinstance(optional, str):
            raise ValueError(f"features={optional!r}: must be a list of names, not a string")
        opt = [f for f in optional if f not in MANDATORY_FEATURES]
        unknown = sorted(set(opt) - set(OPTIONAL_FEATURES))
        if unknown:
            raise ValueError(
                f"features: unknown name(s) {unknown}; choose from {list(OPTIONAL_FEATURES)}"
            )
        if len(set(opt)) != len(opt):
            raise ValueError(f"features={list(optional)!r}: repeated name")
        if not (np.isfinite(speed_obs_max) and speed_obs_max > 1.0):
            raise ValueError(f"speed_obs_max={speed_obs_max!r}: must be a finite number > 1")
        if dtype not in ("float32", "float64"):
            raise ValueError(f"obs_dtype={dtype!r}: must be 'float32' or 'float64'")
        return cls(MANDATORY_FEATURES + tuple(opt), float(speed_obs_max), dtype)

    @property
    def size(self) -> int:
        """Number of columns ``k``."""
        return len(self.features)

    def index(self, name: str) -> int:
        """Column of feature ``name``."""
        return self.features.index(name)

    @property
    def low(self) -> np.ndarray:
        """``(k,)`` lower bounds."""
        return np.array([_bounds(f, self.speed_obs_max)[0] for f in self.features], self.dtype)

    @property
    def high(self) -> np.ndarray:
        """``(k,)`` upper bounds."""
        return np.array([_bounds(f, self.speed_obs_max)[1] for f in self.features], self.dtype)

    @property
    def needs_neighbours(self) -> bool:
        """Whether any feature reads the neighbour network."""
        return any(f in LOCAL_FEATURES for f in self.features)

    def bird_space(self) -> spaces.Box:
        """The per-bird observation space ``Box(low, high, (k,))``."""
        return spaces.Box(self.low, self.high, (self.size,), np.dtype(self.dtype))

    def flock_space(self, n: int) -> spaces.Box:
        """The whole-flock observation space ``Box((n, k))`` (Gymnasium view)."""
        return spaces.Box(
            np.tile(self.low, (n, 1)),
            np.tile(self.high, (n, 1)),
            (n, self.size),
            np.dtype(self.dtype),
        )

    def table(self) -> str:
        """Markdown index table ``[start, end)`` of the columns (for docs and reprs)."""
        rows = ["| index | feature | low | high |", "|---|---|---|---|"]
        for k, (f, lo, hi) in enumerate(zip(self.features, self.low, self.high, strict=True)):
            rows.append(f"| [{k}, {k + 1}) | {f} | {lo:g} | {hi:g} |")
        return "\n".join(rows)


def action_space(a_max: float) -> spaces.Box:
    """Per-bird action space ``Box(-a_max, a_max, (1,), float32)``: the scalar speed force."""
    return spaces.Box(np.float32(-a_max), np.float32(a_max), (1,), np.float32)
