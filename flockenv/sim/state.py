"""Simulation state (:class:`SimState`) and the starting configurations.

Shapes: ``pos`` and ``vel`` are ``(N, 3)`` float64 (positions in ``[0, L_a)``),
``v0`` and ``speed_force`` are ``(N,)`` float64, ``step`` counts completed steps
(time ``t = step * dt``) and ``key`` is the 64-bit noise-stream key. Together
they determine the rest of a trajectory exactly, which is what checkpoints save.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flockenv.sim.config import ConfigError, SimConfig
from flockenv.sim.rng import noise_key
from flockenv.sim.space import wrap_into


@dataclass
class SimState:
    """Everything that determines the future of a run.

    Attributes:
        pos: ``(N, 3)`` float64 positions in ``[0, L_a)``.
        vel: ``(N, 3)`` float64 velocities.
        v0: ``(N,)`` float64 per-bird reference speeds.
        speed_force: ``(N,)`` float64 external scalar speed force (``control="external"``).
        step: number of completed steps.
        key: noise-stream key (``np.uint64``).
    """

    pos: np.ndarray
    vel: np.ndarray
    v0: np.ndarray
    speed_force: np.ndarray
    step: int
    key: np.uint64

    def copy(self) -> SimState:
        """Deep copy."""
        return SimState(
            self.pos.copy(),
            self.vel.copy(),
            self.v0.copy(),
            self.speed_force.copy(),
            int(self.step),
            np.uint64(self.key),
        )

    def to_arrays(self, prefix: str = "") -> dict[str, np.ndarray]:
        """Flat dict of arrays (for ``np.savez``)."""
        return {
            prefix + f.name: np.asarray(getattr(self, f.name)) for f in dataclasses.fields(self)
        }

    @classmethod
    def from_arrays(cls, data, prefix: str = "") -> SimState:
        """Inverse of :meth:`to_arrays`."""
        return cls(
            pos=np.array(data[prefix + "pos"], dtype=np.float64),
            vel=np.array(data[prefix + "vel"], dtype=np.float64),
            v0=np.array(data[prefix + "v0"], dtype=np.float64),
            speed_force=np.array(data[prefix + "speed_force"], dtype=np.float64),
            step=int(data[prefix + "step"]),
            key=np.uint64(data[prefix + "key"]),
        )


def lattice_positions(box: np.ndarray) -> np.ndarray:
    """Simple cubic lattice of spacing 1 filling the box (``N = L1 L2 L3``).

    Sites sit at half-integers, away from the box faces. Particles are ordered
    with the last axis fastest, which keeps memory order spatially local.
    """
    axes = [np.arange(int(s), dtype=np.float64) + 0.5 for s in box]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    return grid.reshape(-1, 3)


def initial_state(config: SimConfig, seed: int | None, v0: np.ndarray | None = None) -> SimState:
    """Starting state for ``config`` drawn from ``seed`` only.

    Args:
        config: the run's parameters (``init`` selects lattice / random / snapshot).
        seed: seed of all randomness of the run (initial state, ``v0`` spread, noise).
        v0: optional ``(N,)`` per-bird reference speeds overriding ``config.v0``.

    Returns:
        The state at step 0.
    """
    n = config.N
    box = config.box_array
    # One SeedSequence, two independent children: the initial-state RNG and the
    # noise key. seed=None draws OS entropy once for both.
    init_ss, noise_ss = np.random.SeedSequence(seed).spawn(2)
    rng = np.random.default_rng(init_ss)
    key = noise_key(noise_ss)
    if v0 is None:
        v0_arr = np.full(n, config.v0)
        if config.v0_spread > 0:
            v0_arr = config.v0 * (1.0 + config.v0_spread * rng.standard_normal(n))
    else:
        v0_arr = np.array(v0, dtype=np.float64).reshape(-1)
        if v0_arr.shape != (n,):
            raise ConfigError(
                f"v0: expected shape ({n},) (one reference speed per bird), got {np.shape(v0)}"
            )
    if not np.all(np.isfinite(v0_arr)) or np.any(v0_arr <= 0):
        raise ConfigError("v0: per-bird reference speeds must be finite and > 0")
    if config.init == "lattice":
        pos = lattice_positions(box)
        vel = np.zeros((n, 3))
        vel[:, 0] = v0_arr
    elif config.init == "random":
        pos = rng.random((n, 3)) * box
        u = rng.standard_normal((n, 3))
        vel = u / np.linalg.norm(u, axis=1, keepdims=True) * v0_arr[:, None]
    else:
        pos, vel = load_snapshot(config.init_file, config)
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    wrap_into(pos, box)
    return SimState(
        pos=pos,
        vel=np.ascontiguousarray(vel, dtype=np.float64),
        v0=v0_arr,
        speed_force=np.zeros(n),
        step=0,
        key=key,
    )


def load_snapshot(path: str | Path | None, config: SimConfig) -> tuple[np.ndarray, np.ndarray]:
    """Read ``pos`` and ``vel`` from an ``.npz`` snapshot and check it fits ``config``.

    Args:
        path: ``.npz`` file with ``pos`` and ``vel`` of shape ``(N, 3)`` (optionally ``box``).
        config: the run's parameters.

    Returns:
        ``(pos, vel)`` float64 arrays.
    """
    if path is None:
        raise ConfigError("init_file: needed for init='snapshot'")
    with np.load(path) as data:
        if "pos" not in data or "vel" not in data:
            raise ConfigError(f"init_file={path!s}: must contain arrays 'pos' and 'vel'")
        pos = np.array(data["pos"], dtype=np.float64)
        vel = np.array(data["vel"], dtype=np.float64)
        box = np.array(data["box"], dtype=np.float64) if "box" in data else None
    n = config.N
    for name, arr in (("pos", pos), ("vel", vel)):
        if arr.shape != (n, 3):
            raise ConfigError(
                f"init_file={path!s}: '{name}' has shape {arr.shape}, config needs ({n}, 3)"
            )
        if not np.all(np.isfinite(arr)):
            raise ConfigError(f"init_file={path!s}: '{name}' contains NaN or inf")
    if box is not None and not np.allclose(np.broadcast_to(box, (3,)), config.box_array):
        raise ConfigError(
            f"init_file={path!s}: snapshot box {box.tolist()} differs from config box "
            f"{config.box_array.tolist()}"
        )
    return pos, vel
