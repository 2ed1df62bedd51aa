"""The :class:`Simulation` driver: state, neighbour bookkeeping and the step loop."""

from __future__ import annotations

import math

import numpy as np

from flockenv.sim.cells import cell_grid
from flockenv.sim.config import SimConfig
from flockenv.sim.integrate import count_bad, run_metric_serial, step_brute_metric, step_csr
from flockenv.sim.neighbors import (
    CellGeometry,
    csr_from_table,
    topological_neighbours_brute,
    topological_neighbours_cells,
    verlet_list_brute,
)
from flockenv.sim.state import SimState, initial_state

#: Metric flocks up to this size use the single-threaded multi-step driver (measured
#: crossover, benchmarks/bench_sim.py: 1.2x faster at N = 27, 0.7x at N = 64).
SERIAL_MAX_N = 32
#: ... and only for calls of at least this many steps: the driver builds a fresh Verlet
#: list per call, which a single step does not repay (the per-step path keeps its list).
SERIAL_MIN_STEPS = 4


class SimulationUnstableError(RuntimeError):
    """The integration blew up (NaN/inf or runaway speeds); the message names the likely cause."""


class Simulation:
    """A periodic 3D flock advanced by the paper's Euler scheme.

    Args:
        config: validated parameters.
        seed: seed of every random draw (initial state, ``v0`` spread, noise). The
            trajectory is a pure function of ``(config, seed)`` whatever the thread
            count, the neighbour method or how ``step`` calls are split.
        state: start from this state instead (e.g. a checkpoint); ``seed`` is then unused.
        v0: optional ``(N,)`` per-bird reference speeds (heterogeneous flocks).

    Example:
        >>> from flockenv.sim import SimConfig, Simulation
        >>> sim = Simulation(SimConfig(L=4, control="linear", g=1.0, T=0.01), seed=0)
        >>> sim.step(10).step_count
        10
        >>> sim.pos.shape, sim.vel.shape
        ((64, 3), (64, 3))
    """

    def __init__(
        self,
        config: SimConfig,
        seed: int | None = None,
        *,
        state: SimState | None = None,
        v0: np.ndarray | None = None,
    ) -> None:
        if not isinstance(config, SimConfig):
            raise TypeError(f"config must be a SimConfig, got {type(config).__name__}")
        self.config = config
        self.seed = seed
        self.box = config.box_array
        self.N = config.N
        if state is None:
            state = initial_state(config, seed, v0=v0)
        elif v0 is not None:
            raise ValueError("v0: pass per-bird speeds in the state, not beside it")
        self._set_state(state)
        c = config
        self._r_cut2 = c.r_c * c.r_c if c.interaction == "metric" else math.inf
        self._limit2 = (c.max_speed_factor * float(np.max(self._v0))) ** 2
        if c.interaction == "metric" and c.neighbours == "verlet":
            self._geom = CellGeometry(self.box, c.r_c + c.skin)
        elif c.interaction == "metric" and c.neighbours == "cells":
            self._geom = CellGeometry(self.box, c.r_c)
        else:
            self._geom = None
        # Grid for adjacency() (exact n_ij at r_c); shared with the "cells" list.
        self._adj_geom = self._geom if c.neighbours == "cells" else None
        # Topological search: cells of ~1.5 hold ~3 birds at density 1, so the
        # first 27-cell shell usually contains the n_c = 6 nearest.
        self._topo_ncell = cell_grid(self.box, 1.5)
        self._list: tuple[np.ndarray, np.ndarray] | None = None
        self._counts = np.zeros(self.N, dtype=np.int64)
        self._counts_valid = False
        self.n_rebuilds = 0
        # Small metric flocks run whole step batches in one single-threaded numba
        # call (same trajectory bitwise; see run_metric_serial).
        self._serial = (
            c.interaction == "metric" and c.neighbours == "verlet" and self.N <= SERIAL_MAX_N
        )

    # ------------------------------------------------------------------ state
    def _set_state(self, state: SimState) -> None:
        n = self.N
        for name, shape in (("pos", (n, 3)), ("vel", (n, 3)), ("v0", (n,)), ("speed_force", (n,))):
            arr = getattr(state, name)
            if np.shape(arr) != shape:
                raise ValueError(f"state.{name}: expected shape {shape}, got {np.shape(arr)}")
        self._pos = np.ascontiguousarray(state.pos, dtype=np.float64).copy()
        self._vel = np.ascontiguousarray(state.vel, dtype=np.float64).copy()
        self._pos_buf = np.empty_like(self._pos)
        self._vel_buf = np.empty_like(self._vel)
        self._v0 = np.array(state.v0, dtype=np.float64)
        self._force = np.array(state.speed_force, dtype=np.float64)
        self.step_count = int(state.step)
        self._key = np.uint64(state.key)
        self._list = None

    def get_state(self) -> SimState:
        """A copy of the full state (enough to continue the run exactly)."""
        return SimState(
            self._pos.copy(),
            self._vel.copy(),
            self._v0.copy(),
            self._force.copy(),
            self.step_count,
            self._key,
        )

    def set_state(self, state: SimState) -> None:
        """Replace the state (e.g. restore a checkpoint)."""
        self._set_state(state)
        self._counts_valid = False

    @property
    def pos(self) -> np.ndarray:
        """``(N, 3)`` positions in ``[0, L_a)`` (read-only view)."""
        v = self._pos.view()
        v.flags.writeable = False
        return v

    @property
    def vel(self) -> np.ndarray:
        """``(N, 3)`` velocities (read-only view)."""
        v = self._vel.view()
        v.flags.writeable = False
        return v

    @property
    def v0(self) -> np.ndarray:
        """``(N,)`` per-bird reference speeds (read-only view)."""
        v = self._v0.view()
        v.flags.writeable = False
        return v

    @property
    def t(self) -> float:
        """Elapsed time ``step_count * dt``."""
        return self.step_count * self.config.dt

    @property
    def neighbour_counts(self) -> np.ndarray:
        """``(N,)`` interacting-neighbour counts ``n_i = sum_j n_ij`` of the current positions."""
        if not self._counts_valid:
            offsets, _ = self.adjacency()
            self._counts = np.diff(offsets)
            self._counts_valid = True
        return self._counts.copy()

    def set_speed_force(self, force: np.ndarray | float) -> None:
        """Set the external scalar speed force ``f_i`` (``F_sc = f_i v_hat_i``), held until changed.

        Args:
            force: ``(N,)`` array or a scalar (same force for all birds), finite.
        """
        if self.config.control != "external":
            raise ValueError(
                f"set_speed_force: config.control={self.config.control!r}; use control='external'"
            )
        f = (
            np.broadcast_to(np.asarray(force, dtype=np.float64), (self.N,))
            if np.ndim(force) == 0
            else np.asarray(force, dtype=np.float64)
        )
        if f.shape != (self.N,):
            raise ValueError(f"speed force: expected shape ({self.N},), got {np.shape(force)}")
        if not np.all(np.isfinite(f)):
            bad = int(np.flatnonzero(~np.isfinite(f))[0])
            raise ValueError(f"speed force: non-finite value for bird {bad}")
        self._force[:] = f

    # -------------------------------------------------------------- neighbours
    def _build_list(self) -> None:
        c = self.config
        if c.interaction == "topological":
            if c.neighbours == "brute":
                table = topological_neighbours_brute(self._pos, self.box, c.n_c)
            else:
                table = topological_neighbours_cells(self._pos, self.box, c.n_c, self._topo_ncell)
            self._list = csr_from_table(table)
        elif c.neighbours == "brute":
            self._list = verlet_list_brute(self._pos, self.box, c.r_c)
        else:
            self._list = self._geom.verlet(self._pos)
        self._ref_pos = self._pos.copy()
        self._ref_step = self.step_count
        self._ref_vbar = self._vel.mean(axis=0)
        self.n_rebuilds += 1

    def adjacency(self) -> tuple[np.ndarray, np.ndarray]:
        """Interacting neighbours ``n_ij`` of the current positions, as CSR ``(offsets, nbrs)``.

        Row ``i`` lists the ``j`` with ``n_ij = 1`` in increasing order (metric:
        ``r_ij < r_c``; topological: the ``n_c`` nearest).
        """
        c = self.config
        if c.interaction == "topological":
            return csr_from_table(
                topological_neighbours_cells(self._pos, self.box, c.n_c, self._topo_ncell)
            )
        if self._adj_geom is None:  # the cell table depends only on box and r_c: build once
            self._adj_geom = CellGeometry(self.box, c.r_c)
        return self._adj_geom.verlet(self._pos)

    # ------------------------------------------------------------------- step
    def step(self, n: int = 1) -> Simulation:
        """Advance ``n`` Euler steps (speed force held fixed).

        Raises:
            SimulationUnstableError: a speed became non-finite or exceeded
                ``max_speed_factor * max(v0)``; the state is left at the last good step.
        """
        if int(n) != n or n < 0:
            raise ValueError(f"n: number of steps must be a non-negative integer, got {n!r}")
        c = self.config
        law = c.control_code
        n = int(n)
        if self._serial and n >= SERIAL_MIN_STEPS:
            self._step_serial(n, law)
            return self
        half_skin2 = (0.5 * c.skin) ** 2
        shift = np.zeros(3)
        for _ in range(n):
            if c.neighbours == "brute" and c.interaction == "metric":
                step_brute_metric(
                    self._pos,
                    self._vel,
                    self._pos_buf,
                    self._vel_buf,
                    self._r_cut2,
                    c.J,
                    law,
                    self._v0,
                    c.g,
                    c.lam,
                    self._force,
                    c.dt,
                    c.noise_std,
                    self._key,
                    self.step_count,
                    self.box,
                    self._counts,
                )
                n_bad = count_bad(self._vel_buf, self._limit2)
            else:
                if self._list is None or c.neighbours != "verlet" or c.interaction != "metric":
                    self._build_list()
                shift[:] = (self.step_count + 1 - self._ref_step) * c.dt * self._ref_vbar
                offsets, nbrs = self._list
                max_d2, n_bad = step_csr(
                    self._pos,
                    self._vel,
                    self._pos_buf,
                    self._vel_buf,
                    offsets,
                    nbrs,
                    self._r_cut2,
                    c.J,
                    law,
                    self._v0,
                    c.g,
                    c.lam,
                    self._force,
                    c.dt,
                    c.noise_std,
                    self._key,
                    self.step_count,
                    self.box,
                    self._ref_pos,
                    shift,
                    self._counts,
                    self._limit2,
                )
                if max_d2 > half_skin2:
                    # Some bird moved > skin/2 relative to the flock's drift: the next
                    # step could miss a pair, so rebuild before it.
                    self._list = None
            if n_bad:
                self._unstable(n_bad)
            self._pos, self._pos_buf = self._pos_buf, self._pos
            self._vel, self._vel_buf = self._vel_buf, self._vel
            self.step_count += 1
        # Counts written by the kernel belong to the positions before the last step.
        self._counts_valid = False
        return self

    def _step_serial(self, n: int, law: int) -> None:
        c = self.config
        g = self._geom
        pos, vel, pbuf, vbuf, done, n_bad = run_metric_serial(
            n,
            self._pos,
            self._vel,
            self._pos_buf,
            self._vel_buf,
            c.r_c,
            c.skin,
            c.J,
            law,
            self._v0,
            c.g,
            c.lam,
            self._force,
            c.dt,
            c.noise_std,
            self._key,
            self.step_count,
            self.box,
            self._counts,
            self._limit2,
            g.ncell,
            g.table,
            g.tcount,
        )
        self._pos, self._vel, self._pos_buf, self._vel_buf = pos, vel, pbuf, vbuf
        self.step_count += int(done)
        self._list = None  # the serial driver keeps its own list
        self._counts_valid = False
        if n_bad:
            self._unstable(int(n_bad))

    def _unstable(self, n_bad: int) -> None:
        c = self.config
        raise SimulationUnstableError(
            f"step {self.step_count + 1}: {n_bad} bird(s) reached a non-finite speed or one above "
            f"max_speed_factor * max(v0) = {math.sqrt(self._limit2):.3g}. The explicit Euler step "
            f"is unstable: dt={c.dt} is likely too large for J={c.J}, control={c.control!r} "
            f"(g={c.g}, lam={c.lam}) and the local neighbour counts; reduce dt (or the external "
            "speed force)."
        )
