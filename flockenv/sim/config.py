"""The validated parameter set of one simulation (:class:`SimConfig`).

Every field is a YAML key; unknown keys and impossible values raise
:class:`ConfigError`, whose message names the field and the fix. Parameter
names follow the paper (Cavagna et al., *Marginal speed confinement*):
``J, r_c, n_c, T, v0, g, lam, dt, L``. Derived values (``box``, ``N``, the
noise amplitude, ...) are properties, never stored twice.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

# The error type and the mapping -> dataclass helper live in the project's base layer
# (standard library only), shared with the env and the scripts.
from flockenv.config import ConfigError, dataclass_from_dict, load_yaml_mapping, parse_overrides

CONTROLS = ("linear", "marginal", "quartic", "none", "external")
INTERACTIONS = ("metric", "topological")
INITS = ("lattice", "random", "snapshot")
NEIGHBOUR_METHODS = ("verlet", "cells", "brute")

#: Integer codes of the speed-control laws used inside the kernels.
CONTROL_CODE = {"none": 0, "linear": 1, "marginal": 2, "quartic": 3, "external": 4}


#: Fields that change only the engine's speed, never a trajectory, and that result
#: identities leave out (:meth:`SimConfig.identity_dict`).
SPEED_ONLY_FIELDS = ("adaptive_skin",)


@dataclass(frozen=True)
class SimConfig:
    """Parameters of a 3D self-propelled-particle flock (paper, Methods).

    Dynamics (Euler, eq. 18 of the paper)::

        v_i(t+dt) = v_i + dt (F_int + F_sc) + sqrt(2 T dt) * xi_i,   xi_i ~ N(0, 1)^3
        x_i(t+dt) = x_i + dt v_i(t)
        F_int     = -J sum_j n_ij (v_i - v_j)

    Attributes:
        L: cube side (positions in ``[0, L)^3``); density is 1, so ``N = L**3``.
            Ignored when ``box`` is given.
        box: optional elongated box ``(L1, L2, L3)``; ``N = L1 * L2 * L3``. Sides must be
            integers so that the lattice start (spacing 1) fills the box.
        J: alignment strength (1/time).
        interaction: ``"metric"`` (``n_ij = 1`` iff ``r_ij < r_c``) or ``"topological"``
            (``n_ij = 1`` iff ``j`` is one of the ``n_c`` nearest neighbours of ``i``;
            the matrix is then not symmetric).
        r_c: metric interaction radius (length; 1.2 gives 6 lattice neighbours).
        n_c: number of topological neighbours.
        control: speed-control law: ``"linear"`` ``F = 2 g v_hat (v0 - |v|)``;
            ``"marginal"`` ``F = 8 lam / v0^6 v (v0^2 - |v|^2)^3``; ``"quartic"``
            ``F = g / v0^2 v (v0^2 - |v|^2)`` from ``V = g / (4 v0^2) (v.v - v0^2)^2``, the
            p = 2 O(n) potential normalised so that near ``v0`` it equals the linear
            ``V = g (|v| - v0)^2`` to leading order; ``"none"``; ``"external"``, a per-bird
            scalar force along ``v_hat`` set by the caller (the RL hook).
        v0: reference speed (length/time).
        v0_spread: relative standard deviation of per-bird reference speeds,
            ``v0_i = v0 (1 + v0_spread * z_i)``, drawn from the seed (0 = homogeneous).
        g: stiffness of linear and quartic control (1/time).
        lam: amplitude of marginal control (1/time).
        T: effective temperature; noise variance per component ``2 T dt``.
        dt: time step.
        init: ``"lattice"`` (cubic lattice spacing 1, all ``v = v0 x_hat``: the paper's
            polarized start), ``"random"`` (uniform positions, isotropic directions at
            speed ``v0``) or ``"snapshot"`` (positions and velocities from ``init_file``).
        init_file: ``.npz`` with ``pos`` and ``vel`` arrays (and optionally ``box``), for
            ``init="snapshot"``.
        neighbours: ``"verlet"`` (cell-built Verlet list, rebuilt when any bird moved more
            than ``skin / 2`` relative to the flock's drift), ``"cells"`` (cell list every
            step) or ``"brute"`` (all pairs; the reference twin). Only affects speed:
            trajectories are bitwise identical.
        skin: Verlet skin (length): of the first list, and the largest a rebuild
            picks when ``adaptive_skin``.
        max_speed_factor: the run stops with :class:`SimulationUnstableError` when a
            speed exceeds this multiple of the largest ``v0`` or is not finite.
        adaptive_skin: each Verlet rebuild picks its skin in ``(0, skin]`` from how
            long the previous list lasted (:func:`flockenv.sim.neighbors.next_skin`:
            a slowly rewiring flock gets a thinner list, fewer candidates per step);
            ``False`` keeps ``skin`` for every build. Only affects speed:
            trajectories are bitwise identical.
    """

    L: int = 16
    box: tuple[int, int, int] | None = None
    J: float = 1.0
    interaction: str = "metric"
    r_c: float = 1.2
    n_c: int = 6
    control: str = "marginal"
    v0: float = 1.0
    v0_spread: float = 0.0
    g: float = 1.0
    lam: float = 1.0
    T: float = 0.05
    dt: float = 0.01
    init: str = "lattice"
    init_file: str | None = None
    neighbours: str = "verlet"
    skin: float = 0.4
    max_speed_factor: float = 20.0
    adaptive_skin: bool = True

    # ------------------------------------------------------------------ derived
    @property
    def box_array(self) -> np.ndarray:
        """``(3,)`` float64 box sides ``(L1, L2, L3)``."""
        sides = self.box if self.box is not None else (self.L, self.L, self.L)
        return np.asarray(sides, dtype=np.float64)

    @property
    def N(self) -> int:  # noqa: N802 - the paper's symbol
        """Number of birds, ``L1 L2 L3`` (density 1)."""
        return int(round(float(np.prod(self.box_array))))

    @property
    def noise_std(self) -> float:
        """Per-component noise standard deviation per step, ``sqrt(2 T dt)``."""
        return math.sqrt(2.0 * self.T * self.dt)

    @property
    def control_code(self) -> int:
        """Integer code of ``control`` used by the kernels."""
        return CONTROL_CODE[self.control]

    @property
    def expected_neighbours(self) -> float:
        """Mean neighbour count of a uniform density-1 gas: ``4/3 pi r_c^3`` or ``n_c``."""
        if self.interaction == "topological":
            return float(self.n_c)
        return 4.0 / 3.0 * math.pi * self.r_c**3

    @property
    def kernel_params(self):  # -> flockenv.sim.params.KernelParams
        """The scalars of the step kernels as one :class:`~flockenv.sim.params.KernelParams`.

        Field by field: ``J, g, lam, dt`` as given; ``law = control_code``;
        ``noise_std = sqrt(2 T dt)``; ``r_cut2 = r_c**2`` (metric) or ``inf``
        (topological); ``r_list = r_c + skin``; ``half_skin2 = (skin / 2)**2``;
        ``limit2 = (max_speed_factor * v0)**2``.
        """
        # Imported here so that this module's imports stay those of the config layer.
        from flockenv.sim.params import KernelParams

        return KernelParams(
            J=float(self.J),
            law=int(self.control_code),
            g=float(self.g),
            lam=float(self.lam),
            dt=float(self.dt),
            noise_std=float(self.noise_std),
            r_cut2=float(self.r_c * self.r_c) if self.interaction == "metric" else math.inf,
            r_list=float(self.r_c + self.skin),
            half_skin2=float((0.5 * self.skin) ** 2),
            limit2=float((self.max_speed_factor * self.v0) ** 2),
        )

    # --------------------------------------------------------------- validation
    def __post_init__(self) -> None:
        self._check()

    def _check(self) -> None:
        def bad(name: str, msg: str) -> ConfigError:
            return ConfigError(f"{name}={getattr(self, name)!r}: {msg}")

        def integral(val: Any) -> bool:
            """An integer-valued real number (``4`` or ``4.0``; not ``True``, ``"4"``, NaN)."""
            return (
                isinstance(val, int | float | np.integer | np.floating)
                and not isinstance(val, bool)
                and math.isfinite(val)
                and int(val) == val
            )

        for name in (
            "J",
            "r_c",
            "v0",
            "v0_spread",
            "g",
            "lam",
            "T",
            "dt",
            "skin",
            "max_speed_factor",
        ):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, int | float) or not math.isfinite(val):
                raise bad(name, "must be a finite number")
        if not isinstance(self.adaptive_skin, bool | np.bool_):
            raise bad("adaptive_skin", "must be true or false")
        # Types before values: a string or a list where a number belongs must raise
        # ConfigError naming the field, not a bare ValueError/TypeError from int().
        if self.box is not None:
            box = self.box
            if isinstance(box, str | Mapping) or not hasattr(box, "__len__") or len(box) != 3:
                raise bad("box", "must be a list of three sides (L1, L2, L3)")
            if not all(integral(s) and s >= 2 for s in box):
                raise bad("box", "sides must be integers >= 2 (density 1, lattice spacing 1)")
            if self.L is not None and not integral(self.L):
                raise bad("L", "must be an integer (it is ignored when box is given) or None")
            sides = box
        else:
            if not integral(self.L) or self.L < 2:
                hint = (
                    "; use box=[L1, L2, L3] for an elongated box"
                    if isinstance(self.L, list | tuple)
                    else ""
                )
                raise bad(
                    "L", f"cube side must be an integer >= 2 (density 1, lattice spacing 1){hint}"
                )
            sides = (self.L, self.L, self.L)
        if self.J < 0:
            raise bad("J", "alignment strength must be >= 0")
        if self.T < 0:
            raise bad("T", "temperature must be >= 0 (noise variance is 2 T dt)")
        if self.dt <= 0:
            raise bad("dt", "time step must be > 0")
        if self.v0 <= 0:
            raise bad("v0", "reference speed must be > 0")
        if not 0 <= self.v0_spread < 0.5:
            raise bad("v0_spread", "relative spread must be in [0, 0.5)")
        if self.g < 0:
            raise bad("g", "stiffness must be >= 0")
        if self.lam < 0:
            raise bad("lam", "marginal amplitude must be >= 0")
        if self.control not in CONTROLS:
            raise bad("control", f"must be one of {CONTROLS}")
        if self.interaction not in INTERACTIONS:
            raise bad("interaction", f"must be one of {INTERACTIONS}")
        if self.init not in INITS:
            raise bad("init", f"must be one of {INITS}")
        if self.neighbours not in NEIGHBOUR_METHODS:
            raise bad("neighbours", f"must be one of {NEIGHBOUR_METHODS}")
        if self.init_file is not None and not (
            isinstance(self.init_file, str) or hasattr(self.init_file, "__fspath__")
        ):
            raise bad("init_file", "must be a path to a .npz file or None")
        if self.init == "snapshot" and not self.init_file:
            raise bad("init_file", "init='snapshot' needs init_file=path/to/snapshot.npz")
        if self.r_c <= 0:
            raise bad("r_c", "interaction radius must be > 0")
        half = 0.5 * min(sides)
        if self.interaction == "metric" and self.r_c >= half:
            raise bad(
                "r_c",
                f"must be < L/2 = {half:g} (minimum image); enlarge the box or reduce r_c",
            )
        if not integral(self.n_c) or self.n_c < 1:
            raise bad("n_c", "must be a positive integer")
        if self.interaction == "topological" and self.n_c >= self.N:
            raise bad("n_c", f"must be < N = {self.N}")
        if self.skin <= 0:
            raise bad("skin", "Verlet skin must be > 0")
        if self.max_speed_factor <= 1:
            raise bad("max_speed_factor", "must be > 1")
        # Explicit Euler on the alignment term dv/dt = -J Lap v is stable only if
        # dt * lambda_max(J Lap) < 2; lambda_max ~ 2 J n for n neighbours. Require a
        # factor-2 margin on the expected count (birds cluster above it in long runs).
        stiff = 2.0 * self.J * self.expected_neighbours
        if self.control in ("linear", "quartic"):
            stiff += 2.0 * self.g
        if self.dt * stiff >= 1.0:
            raise bad(
                "dt",
                f"too large for stability: dt * (2 J n_nb + 2 g) = {self.dt * stiff:.3g} >= 1; "
                f"use dt < {1.0 / stiff:.3g}",
            )

    # ------------------------------------------------------------- construction
    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SimConfig:
        """Build from a mapping; unknown keys raise :class:`ConfigError`.

        Args:
            data: key/value pairs (YAML-like). ``box`` may be a list.

        Returns:
            The validated config.
        """
        data = dict(data)
        if data.get("box") is not None:
            if isinstance(data["box"], str) or not isinstance(data["box"], Sequence):
                raise ConfigError(f"box={data['box']!r}: must be a list of three sides")
            data["box"] = tuple(data["box"])
        return dataclass_from_dict(cls, data)

    @classmethod
    def from_yaml(
        cls, path: str | Path | None = None, overrides: Sequence[str] | Mapping[str, Any] = ()
    ) -> SimConfig:
        """Load a YAML file (a mapping, optionally under a ``sim:`` key) plus overrides.

        Args:
            path: YAML file, or ``None`` to start from the defaults.
            overrides: ``["key=value", ...]`` (values parsed as YAML) or a mapping.

        Returns:
            The validated config.
        """
        data: dict[str, Any] = {}
        if path is not None:
            data = load_yaml_mapping(path)
            if "sim" in data and isinstance(data["sim"], Mapping):
                data = dict(data["sim"])
        data.update(parse_overrides(overrides))
        return cls.from_dict(data)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data view (YAML/JSON-serialisable)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        if out["box"] is not None:
            out["box"] = list(out["box"])
        return out

    def identity_dict(self) -> dict[str, Any]:
        """:meth:`to_dict` less :data:`SPEED_ONLY_FIELDS`: what names a run's results.

        Result files, sweep stores and snapshot caches key on it, so a field added
        later that changes only the engine's speed leaves the results of earlier
        versions recognised.
        """
        out = self.to_dict()
        for name in SPEED_ONLY_FIELDS:
            out.pop(name)
        return out

    def replace(self, **changes: Any) -> SimConfig:
        """A validated copy with some fields changed."""
        return SimConfig.from_dict({**self.to_dict(), **changes})
