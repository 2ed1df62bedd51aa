r"""The neighbour list of a run: one state object, :func:`allocate` and :func:`update`.

A :class:`NeighbourList` is everything a consumer needs to visit the interacting
pairs of the current positions: CSR arrays (row ``i`` is
``indices[offsets[i]:offsets[i + 1]]``, sorted), what the rows mean (:attr:`kind`),
and the reference state of the rebuild rule. The model is JAX-MD's
``partition.neighbor_list``: :func:`allocate` builds a list, :func:`update` returns
the same object while it still covers the positions and a rebuilt one otherwise.
Lists are never modified in place, so a consumer can hold one safely.

Ownership: :class:`~flockenv.sim.Simulation` owns the list of its run (it is the only
one that knows, from its fused step kernel, how far the birds drifted) and lends it
read-only through :attr:`~flockenv.sim.Simulation.neighbours`; the env's features and
the observables take a list as an argument (``neighbours=``, as freud's
``compute(..., neighbors=nlist)``) and build one with :func:`allocate` only when given
a bare snapshot.

Kinds:

* ``"verlet"``: every pair with :math:`r_{ij} < r_c + \mathrm{skin}` at the build
  positions. It still holds every pair with :math:`r_{ij} < r_c` as long as no bird
  moved more than ``skin / 2`` relative to the flock (:math:`|d_i - c| \le
  \mathrm{skin}/2` for a common shift :math:`c`), so consumers test :math:`r_{ij} <
  r_c` on the current positions.
* ``"metric"``: exactly the pairs with :math:`r_{ij} < r_c` at the build step.
* ``"topological"``: the ``n_c`` nearest neighbours of each bird at the build step
  (:math:`n_{ij}` is then not symmetric).

Exact kinds are valid only for the step they were built at (:attr:`step`). The
``method`` says how a list is built: ``"cells"`` (cell lists, :math:`O(N)`) or
``"brute"`` (all pairs, the reference twins); both give the same list.

Example:
    >>> import numpy as np
    >>> from flockenv.sim.neighbour_list import allocate, update
    >>> from flockenv.sim.state import lattice_positions
    >>> box = np.full(3, 4.0)
    >>> pos = lattice_positions(box)
    >>> nl = allocate(pos, box, kind="verlet", r_c=1.2, skin=0.4)
    >>> nl.kind, nl.n, int(np.diff(nl.offsets)[0])  # 6 at distance 1, 12 at sqrt(2)
    ('verlet', 64, 18)
    >>> update(nl, pos + 0.1) is nl  # the flock moved as a whole: kept
    True
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from flockenv.sim.cells import cell_grid
from flockenv.sim.config import SimConfig
from flockenv.sim.neighbors import (
    CellGeometry,
    csr_from_table,
    max_relative_drift2,
    next_skin,
    topological_neighbours_brute,
    topological_neighbours_cells,
    topological_neighbours_cells_serial,
    verlet_list_brute,
)

KINDS = ("verlet", "metric", "topological")
METHODS = ("cells", "brute")

#: Cell side of the topological search: cells of ~1.5 hold ~3 birds at density 1, so
#: the first 27-cell shell usually contains the n_c = 6 nearest.
TOPOLOGICAL_CELL = 1.5


def _read_only(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a`` (also used by the simulation and batch accessors)."""
    v = a.view()
    v.flags.writeable = False
    return v


@dataclass(frozen=True, eq=False)
class NeighbourList:
    """A neighbour list and the state of its rebuild rule (immutable; see the module doc).

    Attributes:
        kind: ``"verlet"``, ``"metric"`` or ``"topological"`` (module doc).
        method: ``"cells"`` or ``"brute"``: how it is (re)built.
        offsets: ``(N + 1,)`` int64 CSR row starts.
        indices: ``(offsets[N],)`` int64 neighbour indices, each row increasing.
        box: ``(3,)`` box sides (length).
        r_cut: interaction radius ``r_c`` (length); ``inf`` for topological lists.
        r_list: radius the rows cover: ``r_c + skin`` (verlet), ``r_c`` (metric),
            ``inf`` (topological).
        n_c: neighbours per bird (topological), else 0.
        skin: Verlet skin (length), 0 for exact kinds.
        ref_pos: ``(N, 3)`` positions at the build.
        ref_vbar: ``(3,)`` mean velocity at the build (zeros if not given): the
            simulation removes the drift ``(t - t_build) * ref_vbar`` in its rule.
        step: step counter of the build (``None`` for a bare snapshot).
        n_builds: builds of this list's lineage, this one included (``update``
            carries it on), so a consumer can tell whether a call rebuilt.
        serial: build with the single-threaded kernels (small flocks).
        geometry: cached cell geometry reused by :func:`update` (``CellGeometry``,
            the topological cell counts, or ``None`` for brute lists).
        skin_max: the largest skin of the lineage (the first build's; the cell grid
            is sized for ``r_c + skin_max``); 0 for exact kinds.
        adaptive_skin: whether :func:`update` picks each rebuild's skin (at most
            ``skin_max``) from how long the previous list lasted
            (:func:`~flockenv.sim.neighbors.next_skin`); otherwise every build keeps
            ``skin``.
    """

    kind: str
    method: str
    offsets: np.ndarray
    indices: np.ndarray
    box: np.ndarray
    r_cut: float
    r_list: float
    n_c: int
    skin: float
    ref_pos: np.ndarray
    ref_vbar: np.ndarray
    step: int | None
    n_builds: int = 1
    serial: bool = False
    geometry: object = field(default=None, repr=False)
    skin_max: float = 0.0
    adaptive_skin: bool = False

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"kind={self.kind!r}: must be one of {KINDS}")
        if self.method not in METHODS:
            raise ValueError(f"method={self.method!r}: must be one of {METHODS}")

    def __repr__(self) -> str:
        return (
            f"NeighbourList(kind={self.kind!r}, method={self.method!r}, n={self.n}, "
            f"pairs={len(self.indices)}, r_list={self.r_list:g}, n_c={self.n_c}, "
            f"step={self.step}, n_builds={self.n_builds}, writeable={self.writeable})"
        )

    @property
    def n(self) -> int:
        """Number of birds (rows)."""
        return len(self.offsets) - 1

    @property
    def exact(self) -> bool:
        """Whether the rows are exactly ``n_ij`` (at :attr:`step`), not Verlet candidates."""
        return self.kind != "verlet"

    @property
    def half_skin2(self) -> float:
        """``(skin / 2)^2``: the largest drift (squared) a Verlet list tolerates."""
        return (0.5 * self.skin) ** 2

    @property
    def writeable(self) -> bool:
        """Whether the arrays are writable (only the owner's own copy is)."""
        return bool(self.offsets.flags.writeable)

    def read_only(self) -> NeighbourList:
        """This list with read-only views of its arrays (what the owner lends out)."""
        if not self.writeable:
            return self
        return dataclasses.replace(
            self,
            offsets=_read_only(self.offsets),
            indices=_read_only(self.indices),
            ref_pos=_read_only(self.ref_pos),
            ref_vbar=_read_only(self.ref_vbar),
        )


def allocate(
    pos: np.ndarray,
    box: np.ndarray,
    *,
    kind: str,
    method: str = "cells",
    r_c: float | None = None,
    n_c: int | None = None,
    skin: float = 0.0,
    vel: np.ndarray | None = None,
    step: int | None = None,
    serial: bool = False,
    adaptive_skin: bool = False,
) -> NeighbourList:
    """Build a neighbour list of ``pos`` (the first one of a run or of a bare snapshot).

    Args:
        pos: ``(N, 3)`` positions in the box.
        box: ``(3,)`` box sides.
        kind: ``"verlet"`` (needs ``r_c`` and ``skin > 0``), ``"metric"`` (``r_c``) or
            ``"topological"`` (``n_c``).
        method: ``"cells"`` or ``"brute"``.
        r_c: interaction radius (length).
        n_c: topological neighbour count, ``1 <= n_c < N``.
        skin: Verlet skin (length).
        vel: ``(N, 3)`` velocities, for the simulation's drift-corrected rule.
        step: step counter of ``pos`` (``None``: a bare snapshot).
        serial: use the single-threaded builders.
        adaptive_skin: a Verlet list whose rebuilds pick their own skin, at most
            ``skin`` (see :class:`NeighbourList`); ignored for exact kinds.

    Returns:
        The list, ``n_builds = 1``.
    """
    b = np.ascontiguousarray(box, dtype=np.float64).reshape(3)
    if np.ndim(pos) != 2 or np.shape(pos)[1] != 3:
        raise ValueError(f"pos: expected shape (N, 3), got {np.shape(pos)}")
    if kind == "topological":
        if n_c is None or int(n_c) != n_c or not 1 <= n_c < len(pos):
            raise ValueError(f"n_c={n_c!r}: a topological list needs 1 <= n_c < N")
        r_cut = r_list = math.inf
        skin = 0.0
        geometry = cell_grid(b, TOPOLOGICAL_CELL) if method == "cells" else None
    elif kind in ("verlet", "metric"):
        if r_c is None or not r_c > 0:
            raise ValueError(f"r_c={r_c!r}: a metric list needs r_c > 0")
        if kind == "verlet" and not skin > 0:
            raise ValueError(f"skin={skin!r}: a Verlet list needs skin > 0")
        skin = float(skin) if kind == "verlet" else 0.0
        r_cut, r_list = float(r_c), float(r_c) + skin
        geometry = CellGeometry(b, r_list) if method == "cells" else None
    else:
        raise ValueError(f"kind={kind!r}: must be one of {KINDS}")
    if method not in METHODS:
        raise ValueError(f"method={method!r}: must be one of {METHODS}")
    proto = NeighbourList(
        kind=kind,
        method=method,
        offsets=np.zeros(1, dtype=np.int64),
        indices=np.zeros(0, dtype=np.int64),
        box=b,
        r_cut=r_cut,
        r_list=r_list,
        n_c=int(n_c) if kind == "topological" else 0,
        skin=skin,
        ref_pos=np.zeros((0, 3)),
        ref_vbar=np.zeros(3),
        step=step,
        n_builds=0,
        serial=bool(serial),
        geometry=geometry,
        skin_max=skin,
        adaptive_skin=bool(adaptive_skin) and kind == "verlet",
    )
    return _rebuild(proto, pos, vel, step)


def allocate_for(
    config: SimConfig, pos: np.ndarray, vel: np.ndarray, step: int, serial: bool = False
) -> NeighbourList:
    """The list a :class:`~flockenv.sim.Simulation` of ``config`` keeps.

    ``interaction="topological"`` gives a topological list (brute-built for
    ``neighbours="brute"``); metric ``"verlet"`` a Verlet list of ``r_c + skin``;
    metric ``"cells"`` and ``"brute"`` an exact list at ``r_c`` (the brute step kernel
    needs none; the list then serves the consumers).
    """
    c = config
    method = "brute" if c.neighbours == "brute" else "cells"
    if c.interaction == "topological":
        kind = "topological"
    else:
        kind = "verlet" if c.neighbours == "verlet" else "metric"
    return allocate(
        pos,
        c.box_array,
        kind=kind,
        method=method,
        r_c=c.r_c,
        n_c=c.n_c,
        skin=c.skin,
        vel=vel,
        step=step,
        serial=serial,
        adaptive_skin=c.adaptive_skin,
    )


def update(
    nlist: NeighbourList,
    pos: np.ndarray,
    vel: np.ndarray | None = None,
    *,
    step: int | None = None,
    drift2: float | None = None,
) -> NeighbourList:
    """``nlist`` itself if it still covers ``pos``, else a list rebuilt at ``pos``.

    Rule: a list built at this very ``step`` is kept (same positions); an exact list
    of another step is rebuilt; a Verlet list is kept while the squared drift is at
    most ``(skin / 2)^2``. The drift is ``drift2`` when the caller measured it (the
    simulation's step kernel does, relative to ``(t - t_build) * ref_vbar``), else
    :func:`~flockenv.sim.neighbors.max_relative_drift2` relative to the mean
    displacement (bare snapshots). Both are safe: any common shift may be removed.
    A Verlet list with ``adaptive_skin`` is rebuilt with the skin
    :func:`~flockenv.sim.neighbors.next_skin` picks from its lifetime (``step`` less
    the build's step; the skin is kept when either is unknown).

    Args:
        nlist: the current list.
        pos: ``(N, 3)`` current positions.
        vel: ``(N, 3)`` current velocities (stored by a rebuild).
        step: step counter of ``pos`` (``None``: unknown).
        drift2: squared drift of ``pos`` relative to the list, if known.

    Returns:
        ``nlist`` or a new list with ``n_builds = nlist.n_builds + 1``.
    """
    # Called before every step of a run: the cheap tests come first.
    if step is not None and step == nlist.step:
        return nlist
    if nlist.kind == "verlet":
        if drift2 is None:
            _check_n(nlist, pos)
            drift2 = max_relative_drift2(
                np.ascontiguousarray(pos, dtype=np.float64), nlist.ref_pos, nlist.box
            )
        if drift2 <= nlist.half_skin2:
            return nlist
        if nlist.adaptive_skin and step is not None and nlist.step is not None:
            skin = next_skin(nlist.skin, step - nlist.step, nlist.skin_max, nlist.r_cut)
            nlist = dataclasses.replace(nlist, skin=skin, r_list=nlist.r_cut + skin)
    return _rebuild(nlist, pos, vel, step)


def _check_n(nlist: NeighbourList, pos: np.ndarray) -> None:
    if np.shape(pos) != (nlist.n, 3):
        raise ValueError(f"pos: expected shape ({nlist.n}, 3) for this list, got {np.shape(pos)}")


def _rebuild(
    spec: NeighbourList, pos: np.ndarray, vel: np.ndarray | None, step: int | None
) -> NeighbourList:
    """A fresh list of ``pos`` with the definition (kind, radii, geometry) of ``spec``."""
    if spec.n_builds:  # a real list, not allocate()'s prototype
        _check_n(spec, pos)
    p = np.ascontiguousarray(pos, dtype=np.float64)
    b = spec.box
    if spec.kind == "topological":
        if spec.method == "brute":
            table = topological_neighbours_brute(p, b, spec.n_c)
        else:
            build = (
                topological_neighbours_cells_serial if spec.serial else topological_neighbours_cells
            )
            table = build(p, b, spec.n_c, spec.geometry)
        offsets, indices = csr_from_table(table)
    elif spec.method == "brute":
        offsets, indices = verlet_list_brute(p, b, spec.r_list)
    else:
        offsets, indices = spec.geometry.verlet(p, serial=spec.serial, r_list=spec.r_list)
    # The drift reference: the simulation's rule removes the flock's mean motion
    # since the build (a polarised flock moves as a whole without changing pairs).
    vbar = np.zeros(3) if vel is None else np.asarray(vel, dtype=np.float64).mean(axis=0)
    return dataclasses.replace(
        spec,
        offsets=offsets,
        indices=indices,
        ref_pos=p.copy(),
        ref_vbar=vbar,
        step=step,
        n_builds=spec.n_builds + 1,
    )
