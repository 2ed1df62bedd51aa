"""Many independent flocks stepped in one kernel call (:class:`BatchSimulation`).

A reinforcement-learning collector steps tens of small flocks (``N = 27``--``64``)
in lock step; one :class:`~flockenv.sim.Simulation` per flock pays a Python call
and a numba dispatch per flock and step, as much as the physics itself. A
:class:`BatchSimulation` keeps all flocks in one flat buffer with per-flock offsets
(the layout of PufferLib and VMAS) and advances them all in one call
(:mod:`flockenv.sim.batch_kernels`), flocks on threads.

Flocks may differ in size, box, control law and its parameters, ``J``, ``T``,
``dt``, ``v0`` (per bird), seed, step counter and external forces. Each flock's
trajectory is bitwise that of a :class:`~flockenv.sim.Simulation` of the same
config and seed (or state), stepped alone: the batch runs the engine's own step
kernel on the flock's rows. Metric and topological flocks mix freely. The
``neighbours`` method of a config only changes the single-flock engine's speed, so
every metric flock here keeps a Verlet list (``r_c + skin``; with
``adaptive_skin`` each rebuild picks its skin by the rule of
:func:`flockenv.sim.neighbour_list.update`, so the flock rebuilds when and as its
Verlet ``Simulation`` would), which gives the same bits; a topological flock's
``n_c``-nearest table is rebuilt at every step, as in ``Simulation``.

Example:
    >>> from flockenv.sim import BatchSimulation, SimConfig
    >>> cfgs = [SimConfig(L=3, control="linear", g=1.0), SimConfig(L=4, T=0.01)]
    >>> batch = BatchSimulation(cfgs, seeds=[0, 1])
    >>> batch.step(10).step_counts.tolist()
    [10, 10]
    >>> batch.pos(1).shape, batch.sizes
    ((64, 3), (27, 64))
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from flockenv.sim.batch_kernels import (
    DT,
    HALF_SKIN2,
    N_PARAMS,
    R_LIST,
    advance_all,
    advance_all_serial,
    rebuild_flock,
    refresh_stale,
    refresh_stale_serial,
)
from flockenv.sim.cells import cell_grid
from flockenv.sim.config import SimConfig
from flockenv.sim.neighbors import CellGeometry, filter_csr
from flockenv.sim.neighbour_list import TOPOLOGICAL_CELL, NeighbourList, _read_only
from flockenv.sim.simulation import Simulation, SimulationUnstableError
from flockenv.sim.state import SimState, initial_state

__all__ = [
    "SERIAL_MAX_BIRDS",
    "BatchSimulation",
    "BatchSimulationUnstableError",
    "FlockView",
]

#: Batches of at most this many birds in all run on one thread: starting the thread
#: pool costs more than a step of a few dozen birds.
SERIAL_MAX_BIRDS = 64

#: Initial list capacity per bird (entries): a density-1 flock has ~17 candidates
#: within ``r_c + skin = 1.6``; a segment that overflows is grown (rare).
_CAP_PER_BIRD = 48


class BatchSimulationUnstableError(SimulationUnstableError):
    """Some flocks of a batch blew up; :attr:`flocks` are their indices.

    Those flocks are left at their last good step; the others completed the call.

    Attributes:
        flocks: indices of the flocks that failed, increasing.
        messages: per failed flock, the message its ``Simulation`` alone would raise.
    """

    def __init__(self, messages: dict[int, str]) -> None:
        super().__init__("\n".join(f"flock {b}: {m}" for b, m in messages.items()))
        self.flocks: tuple[int, ...] = tuple(messages)
        self.messages: dict[int, str] = dict(messages)


class BatchSimulation:
    """``B`` independent periodic 3D flocks advanced together.

    Args:
        configs: one validated :class:`~flockenv.sim.SimConfig` per flock.
        seeds: one seed per flock (``None`` entries draw fresh entropy), as
            ``Simulation(config, seed)``; unused for flocks given a state.
        states: optional per-flock starting states (``None`` entries start from
            the seed), as ``Simulation(config, state=...)``; copied.

    Attributes:
        configs: the flocks' configs.
        sizes: ``N_b`` of each flock.
        offsets: ``(B + 1,)`` bird offsets: flock ``b`` is rows
            ``offsets[b]:offsets[b + 1]`` of the flat arrays (:attr:`positions`).

    Raises:
        TypeError: a config is not a ``SimConfig``.
        ValueError: no flock, mismatched ``seeds``/``states`` lengths, or a state of
            the wrong shape (naming the flock index and the field).
    """

    def __init__(
        self,
        configs: Sequence[SimConfig],
        seeds: Sequence[int | None] | None = None,
        *,
        states: Sequence[SimState | None] | None = None,
    ) -> None:
        configs = list(configs)
        if not configs:
            raise ValueError("configs: need at least one flock")
        n_flocks = len(configs)
        for name, seq in (("seeds", seeds), ("states", states)):
            if seq is not None and len(seq) != n_flocks:
                raise ValueError(
                    f"{name}: expected one entry per flock ({n_flocks}), got {len(seq)}"
                )
        for b, c in enumerate(configs):
            if not isinstance(c, SimConfig):
                raise TypeError(f"configs[{b}]: expected a SimConfig, got {type(c).__name__}")
        self.configs: tuple[SimConfig, ...] = tuple(configs)
        self.sizes: tuple[int, ...] = tuple(c.N for c in configs)
        off = np.zeros(n_flocks + 1, dtype=np.int64)
        off[1:] = np.cumsum(self.sizes)
        self.offsets = _read_only(off)
        self._off = off
        n_tot = int(off[-1])
        self._pos = np.zeros((n_tot, 3))
        self._vel = np.zeros((n_tot, 3))
        self._pbuf = np.zeros((n_tot, 3))
        self._vbuf = np.zeros((n_tot, 3))
        self._v0 = np.ones(n_tot)
        self._force = np.zeros(n_tot)
        self._counts = np.zeros(n_tot, dtype=np.int64)
        self._params = np.zeros((n_flocks, N_PARAMS))
        self._box = np.stack([c.box_array for c in configs])
        self._key = np.zeros(n_flocks, dtype=np.uint64)
        self._step = np.zeros(n_flocks, dtype=np.int64)
        self._limit2 = np.zeros(n_flocks)
        # Verlet lists: local CSR rows per flock, neighbours in fixed-capacity segments.
        self._rows = np.zeros(n_tot + n_flocks, dtype=np.int64)
        self._topo = [c.interaction == "topological" for c in configs]
        self._n_c = np.array(
            [c.n_c if t else 0 for c, t in zip(configs, self._topo, strict=True)], dtype=np.int64
        )
        # A topological table has exactly n_c entries per bird.
        caps = [
            n * (int(k) if k else min(max(n - 1, 1), _CAP_PER_BIRD))
            for n, k in zip(self.sizes, self._n_c, strict=True)
        ]
        self._seg = np.zeros(n_flocks + 1, dtype=np.int64)
        self._seg[1:] = np.cumsum(caps)
        self._nbrs = np.zeros(int(self._seg[-1]), dtype=np.int64)
        self._ref_pos = np.zeros((n_tot, 3))
        self._ref_vbar = np.zeros((n_flocks, 3))
        self._ref_step = np.zeros(n_flocks, dtype=np.int64)
        self._drift2 = np.full(n_flocks, np.inf)  # inf: no list yet
        # Neighbour sums (W_x, W_y, W_z, n_i) of the current state, valid for flock b
        # while _nsum_step[b] equals its step counter: written by the env's
        # observation pass, taken by the next step instead of a pass over the list.
        self._nsum = np.zeros((n_tot, 4))
        self._nsum_step = np.full(n_flocks, -1, dtype=np.int64)
        self._n_builds = np.zeros(n_flocks, dtype=np.int64)
        # Per flock (skin of the current list, largest skin, r_c, adaptive 1.0 / 0.0):
        # the rebuild rule of neighbour_list.update (batch_kernels.rebuild_flock).
        self._skin = np.zeros((n_flocks, 4))
        self._builds_before = np.zeros(n_flocks, dtype=np.int64)
        # Metric flocks: the Verlet list's cell geometry; topological flocks: the
        # search grid of the topological builder (and no cell table).
        self._geometry = [
            cell_grid(c.box_array, TOPOLOGICAL_CELL)
            if t
            else CellGeometry(c.box_array, c.r_c + c.skin)
            for c, t in zip(configs, self._topo, strict=True)
        ]
        self._ncell = np.stack(
            [g if t else g.ncell for g, t in zip(self._geometry, self._topo, strict=True)]
        ).astype(np.int64)
        tables = [
            np.zeros((0, 27), np.int64) if t else g.table
            for g, t in zip(self._geometry, self._topo, strict=True)
        ]
        counts = [
            np.zeros(0, np.int64) if t else g.tcount
            for g, t in zip(self._geometry, self._topo, strict=True)
        ]
        cell_off = np.zeros(n_flocks + 1, dtype=np.int64)
        cell_off[1:] = np.cumsum([len(c) for c in counts])
        self._cell_off = cell_off
        self._table = np.ascontiguousarray(np.concatenate(tables), dtype=np.int64)
        self._tcount = np.ascontiguousarray(np.concatenate(counts), dtype=np.int64)
        # Outputs of the kernels, reused.
        self._done = np.zeros(n_flocks, dtype=np.int64)
        self._bad = np.zeros(n_flocks, dtype=np.int64)
        self._need = np.zeros(n_flocks, dtype=np.int64)
        self._steps_buf = np.zeros(n_flocks, dtype=np.int64)
        self._bad_total = np.zeros(n_flocks, dtype=np.int64)
        self._all_flocks = np.arange(n_flocks, dtype=np.int64)
        self._serial = n_tot <= SERIAL_MAX_BIRDS
        self._external = np.array([c.control == "external" for c in configs])
        # neighbours(b) copies, keyed by (builds, state generation) of the flock.
        self._generation = [0] * n_flocks
        self._nl_cache: list[tuple | None] = [None] * n_flocks
        for b, c in enumerate(configs):
            st = states[b] if states is not None else None
            if st is None:
                st = initial_state(c, seeds[b] if seeds is not None else None)
            self._load(b, st)

    @classmethod
    def from_simulations(cls, sims: Sequence[Simulation]) -> BatchSimulation:
        """A batch continuing each simulation's current state (the simulations are not changed)."""
        sims = list(sims)
        for b, s in enumerate(sims):
            if not isinstance(s, Simulation):
                raise TypeError(f"sims[{b}]: expected a Simulation, got {type(s).__name__}")
        return cls([s.config for s in sims], states=[s.get_state() for s in sims])

    # ------------------------------------------------------------------ state
    @property
    def n_flocks(self) -> int:
        """Number of flocks ``B``."""
        return len(self.sizes)

    def _check_flock(self, b: int) -> int:
        if isinstance(b, bool) or int(b) != b or not 0 <= int(b) < self.n_flocks:
            raise IndexError(f"flock {b!r}: out of range [0, {self.n_flocks})")
        return int(b)

    def _rows_of(self, b: int) -> slice:
        return slice(int(self._off[b]), int(self._off[b + 1]))

    def _load(self, b: int, state: SimState) -> None:
        n = self.sizes[b]
        for name, shape in (("pos", (n, 3)), ("vel", (n, 3)), ("v0", (n,)), ("speed_force", (n,))):
            arr = getattr(state, name)
            if np.shape(arr) != shape:
                raise ValueError(
                    f"flock {b}: state.{name}: expected shape {shape}, got {np.shape(arr)}"
                )
        sl = self._rows_of(b)
        self._pos[sl] = state.pos
        self._vel[sl] = state.vel
        self._v0[sl] = state.v0
        self._force[sl] = state.speed_force
        self._step[b] = int(state.step)
        self._key[b] = np.uint64(state.key)
        c = self.configs[b]
        # As Simulation: the runaway limit uses the flock's largest reference speed.
        limit2 = (c.max_speed_factor * float(np.max(self._v0[sl]))) ** 2
        self._limit2[b] = limit2
        self._params[b] = tuple(c.kernel_params._replace(limit2=limit2))
        self._skin[b] = (c.skin, c.skin, c.r_c, float(c.adaptive_skin))  # a first list: skin
        self._builds_before[b] += self._n_builds[b]
        self._n_builds[b] = 0
        self._drift2[b] = np.inf  # a new state needs a new list
        self._nsum_step[b] = -1  # and new neighbour sums
        self._generation[b] += 1

    def get_state(self, b: int) -> SimState:
        """A copy of flock ``b``'s full state (continues exactly in a ``Simulation``)."""
        b = self._check_flock(b)
        sl = self._rows_of(b)
        return SimState(
            self._pos[sl].copy(),
            self._vel[sl].copy(),
            self._v0[sl].copy(),
            self._force[sl].copy(),
            int(self._step[b]),
            np.uint64(self._key[b]),
        )

    def set_state(self, b: int, state: SimState) -> None:
        """Replace flock ``b``'s state (e.g. an episode reset); the others are untouched."""
        self._load(self._check_flock(b), state)

    def simulation(self, b: int) -> Simulation:
        """A standalone :class:`~flockenv.sim.Simulation` continuing flock ``b`` (a copy)."""
        b = self._check_flock(b)
        return Simulation(self.configs[b], state=self.get_state(b))

    def pos(self, b: int) -> np.ndarray:
        """``(N_b, 3)`` positions of flock ``b`` (read-only view, updated in place by steps)."""
        return _read_only(self._pos[self._rows_of(self._check_flock(b))])

    def vel(self, b: int) -> np.ndarray:
        """``(N_b, 3)`` velocities of flock ``b`` (read-only view)."""
        return _read_only(self._vel[self._rows_of(self._check_flock(b))])

    def v0(self, b: int) -> np.ndarray:
        """``(N_b,)`` per-bird reference speeds of flock ``b`` (read-only view)."""
        return _read_only(self._v0[self._rows_of(self._check_flock(b))])

    @property
    def positions(self) -> np.ndarray:
        """``(N_tot, 3)`` positions, flock ``b`` at rows ``offsets[b]:offsets[b+1]``)."""
        return _read_only(self._pos)

    @property
    def velocities(self) -> np.ndarray:
        """``(N_tot, 3)`` velocities of all flocks (read-only view)."""
        return _read_only(self._vel)

    @property
    def reference_speeds(self) -> np.ndarray:
        """``(N_tot,)`` per-bird reference speeds of all flocks (read-only view)."""
        return _read_only(self._v0)

    @property
    def step_counts(self) -> np.ndarray:
        """``(B,)`` completed steps of each flock (read-only view)."""
        return _read_only(self._step)

    @property
    def t(self) -> np.ndarray:
        """``(B,)`` elapsed time ``step_count * dt`` of each flock."""
        return self._step * self._params[:, DT]

    def n_rebuilds(self, b: int) -> int:
        """Neighbour-list builds of flock ``b`` so far (all its states)."""
        b = self._check_flock(b)
        return int(self._builds_before[b] + self._n_builds[b])

    # ----------------------------------------------------------------- forces
    def set_speed_force(self, b: int, force: np.ndarray | float) -> None:
        """Set flock ``b``'s external speed forces ``f_i`` (as ``Simulation.set_speed_force``).

        Args:
            b: flock index; its config needs ``control="external"``.
            force: ``(N_b,)`` array or a scalar, finite.
        """
        b = self._check_flock(b)
        n = self.sizes[b]
        if not self._external[b]:
            raise ValueError(
                f"flock {b}: set_speed_force: configs[{b}].control="
                f"{self.configs[b].control!r}; use control='external'"
            )
        f = np.asarray(force, dtype=np.float64)
        if f.ndim == 0:
            f = np.broadcast_to(f, (n,))
        if f.shape != (n,):
            raise ValueError(
                f"flock {b}: speed force: expected shape ({n},), got {np.shape(force)}"
            )
        if not np.all(np.isfinite(f)):
            bad = int(np.flatnonzero(~np.isfinite(f))[0])
            raise ValueError(f"flock {b}: speed force: non-finite value for bird {bad}")
        self._force[self._rows_of(b)] = f

    def set_speed_forces(self, force: np.ndarray) -> None:
        """Set the speed forces of all flocks from one flat ``(N_tot,)`` array.

        Every flock needs ``control="external"``; rows as in :attr:`offsets`.
        """
        if not self._external.all():
            b = int(np.flatnonzero(~self._external)[0])
            raise ValueError(
                f"flock {b}: set_speed_forces: configs[{b}].control="
                f"{self.configs[b].control!r}; every flock needs control='external' "
                "(or set forces per flock with set_speed_force)"
            )
        f = np.asarray(force, dtype=np.float64)
        n_tot = int(self._off[-1])
        if f.shape != (n_tot,):
            raise ValueError(
                f"speed forces: expected shape ({n_tot},) (all flocks' birds), got {f.shape}"
            )
        finite = np.isfinite(f)
        if not finite.all():
            i = int(np.flatnonzero(~finite)[0])
            b = int(np.searchsorted(self._off, i, side="right") - 1)
            raise ValueError(
                f"flock {b}: speed force: non-finite value for bird {i - int(self._off[b])}"
            )
        self._force[:] = f

    # ------------------------------------------------------------- neighbours
    def _grow(self, need: np.ndarray) -> None:
        """Enlarge the list segments of the flocks with ``need > 0`` to twice the need."""
        caps = np.diff(self._seg)
        caps = np.where(need > 0, np.maximum(2 * need, caps), caps)
        seg = np.zeros_like(self._seg)
        seg[1:] = np.cumsum(caps)
        nbrs = np.zeros(int(seg[-1]), dtype=np.int64)
        for b in range(self.n_flocks):
            old = self._nbrs[self._seg[b] : self._seg[b + 1]]
            nbrs[seg[b] : seg[b] + len(old)] = old
        self._seg, self._nbrs = seg, nbrs

    def _refresh_one(self, b: int) -> None:
        """Rebuild flock ``b``'s list if its drift exceeds ``skin / 2`` (the step's rule)."""
        while self._drift2[b] > self._params[b, HALF_SKIN2]:
            need = rebuild_flock(
                b, self._pos, self._vel, self._off, self._rows, self._nbrs, self._seg,
                self._ref_pos, self._ref_vbar, self._ref_step, self._step, self._box,
                self._params, self._ncell, self._table, self._tcount, self._cell_off,
                self._n_c, self._n_builds, self._skin,
            )  # fmt: skip
            if need:
                grow = np.zeros(self.n_flocks, dtype=np.int64)
                grow[b] = need
                self._grow(grow)
            else:
                self._drift2[b] = 0.0
                self._n_builds[b] += 1

    def refresh_neighbours(self, flocks: np.ndarray | None = None) -> None:
        """Bring the lists of ``flocks`` (default: all) up to date, in one kernel call.

        The rebuilds :meth:`neighbours` makes one flock at a time (same rule, same
        lists, same build counts), for many flocks at once: a collector that observes
        every flock after a batched step reads all their lists, and one call per
        flock would pay a dispatch each. Afterwards each flock's list (rows of the
        flat CSR arrays, see :mod:`flockenv.sim.batch_kernels`) is current for its
        positions and the next :meth:`step` reuses it.

        Args:
            flocks: ``int64`` flock indices (``None``: every flock).
        """
        if flocks is None:
            flocks = self._all_flocks
        kernel = refresh_stale_serial if self._serial else refresh_stale
        need = self._need
        while True:
            kernel(
                flocks, self._pos, self._vel, self._off, self._rows, self._nbrs, self._seg,
                self._ref_pos, self._ref_vbar, self._ref_step, self._step, self._box,
                self._params, self._ncell, self._table, self._tcount, self._cell_off,
                self._n_c, self._drift2, self._n_builds, self._skin, need,
            )  # fmt: skip
            if not need[flocks].any():
                return
            # Some list outgrew its segment: grow those and rebuild them (rare).
            grow = np.zeros(self.n_flocks, dtype=np.int64)
            grow[flocks] = need[flocks]
            self._grow(grow)

    def neighbours(self, b: int) -> NeighbourList:
        """Flock ``b``'s neighbour list, current for its present positions.

        The list the next :meth:`step` uses (no extra build), as an immutable copy
        (read-only arrays) that stays valid when the batch moves on. A metric flock's
        is a Verlet list (``r_c + skin``): consumers test ``r_ij < r_c`` on it, as on
        ``Simulation.neighbours`` of a Verlet run; a topological flock's is its
        ``n_c``-nearest table of this step.
        """
        return self._neighbours(self._check_flock(b))

    def _neighbours(self, b: int) -> NeighbourList:
        # Called once per flock and env step by the env's observations: kept cheap.
        if self._drift2[b] > self._params[b, HALF_SKIN2]:
            self._refresh_one(b)
        key = (self._n_builds[b], self._generation[b])
        hit = self._nl_cache[b]
        if hit is not None and hit[0] == key:
            return hit[1]
        c = self.configs[b]
        o0, o1 = int(self._off[b]), int(self._off[b + 1])
        rows = self._rows[o0 + b : o1 + b + 1].copy()
        s0 = int(self._seg[b])
        topo = self._topo[b]
        nl = NeighbourList(
            kind="topological" if topo else "verlet",
            method="cells",
            offsets=rows,
            indices=self._nbrs[s0 : s0 + int(rows[-1])].copy(),
            box=self._box[b].copy(),
            r_cut=math.inf if topo else float(c.r_c),
            r_list=math.inf if topo else float(self._params[b, R_LIST]),
            n_c=int(c.n_c) if topo else 0,
            skin=0.0 if topo else float(self._skin[b, 0]),
            ref_pos=self._ref_pos[o0:o1].copy(),
            ref_vbar=self._ref_vbar[b].copy(),
            step=int(self._ref_step[b]),
            n_builds=max(1, int(self._n_builds[b])),
            serial=True,
            geometry=self._geometry[b],
            skin_max=0.0 if topo else float(c.skin),
            adaptive_skin=not topo and c.adaptive_skin,
        ).read_only()
        self._nl_cache[b] = (key, nl)
        return nl

    # ------------------------------------------------------------------- step
    def step(self, n: int | Sequence[int] | np.ndarray = 1) -> BatchSimulation:
        """Advance every flock ``n`` Euler steps (``n``: one count, or one per flock).

        Speed forces are held fixed. Flocks are independent: one that blows up is
        left at its last good step while the others complete their steps.

        Raises:
            BatchSimulationUnstableError: some flock reached a non-finite speed or one
                above ``max_speed_factor * max(v0)``; its ``flocks`` attribute lists
                them, the message names each flock and the likely cause.
        """
        steps = self._steps_buf
        if type(n) is int and n >= 0:  # the collector's call: skip NumPy's scalar checks
            steps.fill(n)
        elif np.ndim(n) == 0:
            if int(n) != n or n < 0:
                raise ValueError(f"n: number of steps must be a non-negative integer, got {n!r}")
            steps[:] = int(n)
        else:
            arr = np.asarray(n)
            if arr.shape != (self.n_flocks,):
                raise ValueError(
                    f"n: expected one step count per flock ({self.n_flocks},), got {arr.shape}"
                )
            if not np.issubdtype(arr.dtype, np.integer) or np.any(arr < 0):
                raise ValueError(f"n: step counts must be non-negative integers, got {arr!r}")
            steps[:] = arr
        kernel = advance_all_serial if self._serial else advance_all
        bad = self._bad_total  # reused: no allocation per call
        bad.fill(0)
        while True:
            kernel(
                steps, self._pos, self._vel, self._pbuf, self._vbuf, self._v0, self._force,
                self._counts, self._off, self._params, self._box, self._key, self._step,
                self._rows, self._nbrs, self._seg, self._ref_pos, self._ref_vbar,
                self._ref_step, self._drift2, self._ncell, self._table, self._tcount,
                self._cell_off, self._n_builds, self._n_c, self._nsum, self._nsum_step,
                self._skin, self._done, self._bad, self._need,
            )  # fmt: skip
            bad += self._bad
            if not self._need.any():
                break
            # Some list outgrew its segment: grow it, continue those flocks only.
            self._grow(self._need)
            steps[:] = np.where(self._need > 0, steps - self._done, 0)
        if bad.any():
            self._unstable(bad)
        return self

    def _unstable(self, bad: np.ndarray) -> None:
        messages = {}
        for b in (int(k) for k in np.flatnonzero(bad)):
            c = self.configs[b]
            # Simulation's own wording, so a flock's error reads the same in a batch.
            messages[b] = (
                f"step {int(self._step[b]) + 1}: {int(bad[b])} bird(s) reached a "
                "non-finite speed or one above max_speed_factor * max(v0) = "
                f"{math.sqrt(self._limit2[b]):.3g}. The explicit Euler step is unstable: "
                f"dt={c.dt} is likely too large for J={c.J}, control={c.control!r} "
                f"(g={c.g}, lam={c.lam}) and the local neighbour counts; reduce dt (or the "
                "external speed force)."
            )
        raise BatchSimulationUnstableError(messages)

    def flock(self, b: int) -> FlockView:
        """A :class:`FlockView`: flock ``b`` through the :class:`~flockenv.sim.Simulation` API."""
        return FlockView(self, self._check_flock(b))

    def __repr__(self) -> str:
        return f"BatchSimulation(n_flocks={self.n_flocks}, sizes={self.sizes})"


class FlockView:
    """One flock of a :class:`BatchSimulation`, read and driven like a ``Simulation``.

    The attributes and methods a consumer of a ``Simulation`` uses (``config``,
    ``N``, ``box``, ``pos``, ``vel``, ``v0``, ``t``, ``step_count``, ``neighbours``,
    ``adjacency``, ``neighbour_counts``, ``n_rebuilds``, ``get_state``,
    ``set_state``, ``set_speed_force``, ``step``) act on the flock's rows of the
    batch; :meth:`step` advances this flock only.

    Args:
        batch: the batch.
        b: the flock index.
    """

    def __init__(self, batch: BatchSimulation, b: int) -> None:
        self.batch = batch
        self.index = int(b)
        self.config = batch.configs[self.index]
        self.N = batch.sizes[self.index]
        self.box = self.config.box_array
        sl = batch._rows_of(self.index)
        # Views of the flat buffers: the kernels update them in place.
        self._pos = _read_only(batch._pos[sl])
        self._vel = _read_only(batch._vel[sl])
        self._v0 = _read_only(batch._v0[sl])
        self._force = batch._force[sl]  # private: the lock-step check reads it

    @property
    def pos(self) -> np.ndarray:
        """``(N, 3)`` positions (read-only view)."""
        return self._pos

    @property
    def vel(self) -> np.ndarray:
        """``(N, 3)`` velocities (read-only view)."""
        return self._vel

    @property
    def v0(self) -> np.ndarray:
        """``(N,)`` per-bird reference speeds (read-only view)."""
        return self._v0

    @property
    def step_count(self) -> int:
        """Completed steps."""
        return int(self.batch._step[self.index])

    @property
    def t(self) -> float:
        """Elapsed time ``step_count * dt``."""
        return self.step_count * self.config.dt

    @property
    def neighbours(self) -> NeighbourList:
        """The flock's Verlet list, current for the present positions (read-only)."""
        return self.batch._neighbours(self.index)

    @property
    def n_rebuilds(self) -> int:
        """Neighbour-list builds so far."""
        return self.batch.n_rebuilds(self.index)

    def adjacency(self) -> tuple[np.ndarray, np.ndarray]:
        """Interacting neighbours ``n_ij`` (``r_ij < r_c``) as read-only CSR ``(offsets, nbrs)``."""
        nl = self.neighbours
        offsets, nbrs = filter_csr(self._pos, self.box, nl.offsets, nl.indices, nl.r_cut)
        return _read_only(offsets), _read_only(nbrs)

    @property
    def neighbour_counts(self) -> np.ndarray:
        """``(N,)`` interacting-neighbour counts ``n_i`` of the current positions."""
        return np.diff(self.adjacency()[0])

    def get_state(self) -> SimState:
        """A copy of the flock's full state."""
        return self.batch.get_state(self.index)

    def set_state(self, state: SimState) -> None:
        """Replace the flock's state."""
        self.batch.set_state(self.index, state)

    def set_speed_force(self, force: np.ndarray | float) -> None:
        """Set the flock's external speed forces (``control="external"``)."""
        self.batch.set_speed_force(self.index, force)

    def step(self, n: int = 1) -> FlockView:
        """Advance this flock ``n`` steps (the other flocks stay where they are).

        Raises:
            SimulationUnstableError: as ``Simulation.step`` (same message).
        """
        if int(n) != n or n < 0:
            raise ValueError(f"n: number of steps must be a non-negative integer, got {n!r}")
        counts = np.zeros(self.batch.n_flocks, dtype=np.int64)
        counts[self.index] = int(n)
        try:
            self.batch.step(counts)
        except BatchSimulationUnstableError as exc:
            raise SimulationUnstableError(exc.messages[self.index]) from None
        return self

    def __repr__(self) -> str:
        return f"FlockView(flock={self.index}, N={self.N})"
