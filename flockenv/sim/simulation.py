"""The :class:`Simulation` driver: state, the run's neighbour list and the step loop.

The simulation is the one owner of its run's neighbour list
(:class:`~flockenv.sim.neighbour_list.NeighbourList`): the step kernels use it and
report, fused into the step, how far the birds drifted since it was built, which
is what decides a rebuild. Consumers (the env's features, the observables,
:meth:`Simulation.adjacency`) read it through the read-only
:attr:`Simulation.neighbours` and so never build a second list of the same
positions: a list fetched between steps is the one the next step uses.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numba import get_num_threads

from flockenv.sim.config import SimConfig
from flockenv.sim.integrate import (
    count_bad,
    run_metric,
    step_brute_metric,
    step_csr,
)
from flockenv.sim.neighbors import filter_csr
from flockenv.sim.neighbour_list import NeighbourList, _read_only, allocate_for, update
from flockenv.sim.state import SimState, initial_state

#: Metric Verlet flocks up to this size step single-threaded on any thread count
#: (measured crossover on 2 threads, benchmarks/bench_sim.py: 1.2x faster at N = 27,
#: 0.7x at N = 64), and build their lists with the single-threaded builders; larger
#: ones step and build on numba's threads when it has more than one.
SERIAL_MAX_N = 32
#: ... for calls of at least this many steps: a driver call costs ~5 us more than a
#: per-step one (it passes in and returns the state and list arrays), which about
#: four steps repay (N = 27, 2 cores). The driver continues the simulation's list.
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

    The run's neighbour list is :attr:`neighbours` (read-only; consumers pass it on
    instead of building their own), ``n_ij`` of the current positions
    :meth:`adjacency`.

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
        self._counts = np.zeros(self.N, dtype=np.int64)
        self._builds_before = 0  # list builds of earlier states (set_state)
        self._nl: NeighbourList | None = None
        self._set_state(state)
        c = config
        self._limit2 = (c.max_speed_factor * float(np.max(self._v0))) ** 2
        # Every scalar of the kernels in one tuple; the runaway limit uses the
        # largest per-bird reference speed.
        self._params = c.kernel_params._replace(limit2=self._limit2)
        # What the kernels receive: the same values as a plain tuple, which numba's
        # dispatcher types ~1 us faster per call than a named one (small flocks).
        self._kp = tuple(self._params)
        # Small flocks build their lists single-threaded (N = 27: 21 us vs 28 us with
        # 2 threads); the list is the same either way.
        self._small = self.N <= SERIAL_MAX_N
        # Metric Verlet flocks run whole step batches in one numba call (see step).
        self._driver = c.interaction == "metric" and c.neighbours == "verlet"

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
        # A new state has new positions at possibly the same step counter: the list
        # (whose exact kinds are keyed by step) is dropped.
        if self._nl is not None:
            self._builds_before += self._nl.n_builds
        self._nl = None
        self._drift2 = 0.0  # squared drift of the positions relative to self._nl
        self._lent: NeighbourList | None = None  # read-only view of self._nl
        self._adj: tuple | None = None  # (list, step, exact CSR) cache of adjacency()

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
        return np.diff(self.adjacency()[0])

    @property
    def n_rebuilds(self) -> int:
        """Neighbour-list builds so far (all states of this object)."""
        return self._builds_before + (self._nl.n_builds if self._nl is not None else 0)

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
    def _current_list(self) -> NeighbourList:
        """The list for the present positions: kept, or rebuilt by its rule (once per state)."""
        nl = self._nl
        if nl is None:
            new = allocate_for(self.config, self._pos, self._vel, self.step_count, self._small)
        else:
            new = update(nl, self._pos, self._vel, step=self.step_count, drift2=self._drift2)
        if new is not nl:
            self._nl = new
            self._drift2 = 0.0
        return new

    @property
    def neighbours(self) -> NeighbourList:
        """The run's neighbour list, current for the present positions (read-only arrays).

        The same list object the next :meth:`step` uses: a consumer that fetches it
        between steps (the env's observations) costs no extra build. A Verlet list
        (``neighbours="verlet"``) holds candidates within ``r_c + skin``, to be
        tested against ``r_c``; the other kinds are exact (see
        :mod:`flockenv.sim.neighbour_list`). Built on first use for
        ``neighbours="brute"`` metric runs, whose step needs no list.
        """
        nl = self._current_list()
        if self._lent is None or self._lent_src is not nl:
            self._lent, self._lent_src = nl.read_only(), nl
        return self._lent

    def adjacency(self) -> tuple[np.ndarray, np.ndarray]:
        """Interacting neighbours ``n_ij`` of the current positions, as CSR ``(offsets, nbrs)``.

        Row ``i`` lists the ``j`` with ``n_ij = 1`` in increasing order (metric:
        ``r_ij < r_c``; topological: the ``n_c`` nearest). Read from the run's list
        (a Verlet list filtered at ``r_c``), computed once per step; the arrays are
        read-only.
        """
        nl = self._current_list()
        if self._adj is not None and self._adj[0] is nl and self._adj[1] == self.step_count:
            return self._adj[2]
        if nl.exact:
            offsets, nbrs = nl.offsets, nl.indices
        else:
            offsets, nbrs = filter_csr(self._pos, self.box, nl.offsets, nl.indices, nl.r_cut)
        pair = (_read_only(offsets), _read_only(nbrs))
        self._adj = (nl, self.step_count, pair)
        return pair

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
        n = int(n)
        if self._driver and n >= SERIAL_MIN_STEPS:
            # One numba call for the batch saves a Python call per step. Small flocks
            # and every flock on one numba thread step single-threaded
            # (step_csr_serial), larger ones on threads (step_csr). The trajectory is
            # bitwise the per-step one either way.
            self._step_driver(n, threaded=not (self._small or get_num_threads() == 1))
            return self
        kp = self._kp
        brute = c.neighbours == "brute" and c.interaction == "metric"
        for _ in range(n):
            if brute:
                step_brute_metric(
                    self._pos,
                    self._vel,
                    self._pos_buf,
                    self._vel_buf,
                    self._v0,
                    self._force,
                    self._counts,
                    self._key,
                    self.step_count,
                    self.box,
                    kp,
                )
                n_bad = count_bad(self._vel_buf, self._params.limit2)
                drift2 = 0.0
            else:
                nl = self._current_list()
                # Threads pay off per step even at N = 27 (6.6 us vs 7.5 us serial per
                # call on 2 idle cores); small flocks gain from the batch driver instead.
                drift2, n_bad = step_csr(
                    self._pos,
                    self._vel,
                    self._pos_buf,
                    self._vel_buf,
                    nl.offsets,
                    nl.indices,
                    self._v0,
                    self._force,
                    self._counts,
                    nl.ref_pos,
                    nl.ref_vbar,
                    nl.step,
                    self._key,
                    self.step_count,
                    self.box,
                    kp,
                )
            if n_bad:
                self._unstable(n_bad)
            self._pos, self._pos_buf = self._pos_buf, self._pos
            self._vel, self._vel_buf = self._vel_buf, self._vel
            self.step_count += 1
            # The kernel measured the new positions' drift relative to the list: the
            # next _current_list() rebuilds it if some bird moved more than skin / 2.
            self._drift2 = drift2
        return self

    def _step_driver(self, n: int, threaded: bool) -> None:
        nl = self._current_list()
        g = nl.geometry
        out = run_metric(
            n,
            self._pos,
            self._vel,
            self._pos_buf,
            self._vel_buf,
            self._v0,
            self._force,
            self._counts,
            self._key,
            self.step_count,
            self.box,
            self._kp,
            nl.offsets,
            nl.indices,
            nl.ref_pos,
            nl.ref_vbar,
            nl.step,
            g.ncell,
            g.table,
            g.tcount,
            nl.skin,
            nl.skin_max,
            nl.adaptive_skin,
            nl.r_cut,
            threaded,
        )
        pos, vel, pbuf, vbuf, done, n_bad, offsets, nbrs, ref_pos, ref_vbar, ref_step = out[:11]
        drift2, n_builds, skin = out[11:]
        self._pos, self._vel, self._pos_buf, self._vel_buf = pos, vel, pbuf, vbuf
        self.step_count += int(done)
        if n_builds:  # the driver continued the run's list and rebuilt it on the way
            self._nl = dataclasses.replace(
                nl,
                offsets=offsets,
                indices=nbrs,
                ref_pos=ref_pos,
                ref_vbar=ref_vbar,
                step=int(ref_step),
                n_builds=nl.n_builds + int(n_builds),
                skin=float(skin),
                r_list=nl.r_cut + float(skin),
            )
        self._drift2 = float(drift2)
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
