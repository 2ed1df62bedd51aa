r"""Order parameters and single-snapshot statistics (pure functions of arrays).

All functions take ``vel`` as ``(N, 3)`` float64 and work on saved snapshots as
well as on live simulations.

The network functions (:func:`adjacency`, :func:`neighbour_counts`, :func:`energy`)
take an optional ``neighbours=`` list (freud's ``compute(..., neighbors=nlist)``
pattern): pass ``sim.neighbours`` of a live :class:`~flockenv.sim.Simulation` to
reuse the list its step keeps; only a bare snapshot gets a list built here
(:func:`flockenv.sim.neighbour_list.allocate`).
"""

from __future__ import annotations

import numpy as np

from flockenv.sim.neighbors import filter_csr
from flockenv.sim.neighbour_list import NeighbourList, allocate

#: Metric radius of a bare snapshot when none is given (6 lattice neighbours).
DEFAULT_R_C = 1.2


def _vel(vel: np.ndarray) -> np.ndarray:
    v = np.asarray(vel, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] == 0:
        raise ValueError(f"vel: expected shape (N, 3) with N >= 1, got {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError("vel: contains NaN or inf")
    return v


def speeds(vel: np.ndarray) -> np.ndarray:
    """Individual speeds ``v_i = |v_i|``, shape ``(N,)``."""
    return np.linalg.norm(_vel(vel), axis=1)


def mean_speed(vel: np.ndarray) -> float:
    r"""Group mean speed :math:`s = \frac1N \sum_i |\mathbf v_i|` (the paper's ``s``)."""
    return float(speeds(vel).mean())


def polarization(vel: np.ndarray) -> float:
    r"""Polarization :math:`\Phi = \frac1N |\sum_i \mathbf v_i / v_i|` in ``[0, 1]``.

    Birds at exactly zero speed have no heading and contribute nothing.
    """
    v = _vel(vel)
    s = np.linalg.norm(v, axis=1)
    unit = np.divide(v, s[:, None], out=np.zeros_like(v), where=s[:, None] > 0)
    return float(np.linalg.norm(unit.sum(axis=0)) / len(v))


def _box(box: np.ndarray | float) -> np.ndarray:
    b = np.broadcast_to(np.asarray(box, dtype=np.float64), (3,)).copy()
    if not np.all(b > 0) or not np.all(np.isfinite(b)):
        raise ValueError(f"box: sides must be finite and > 0, got {b.tolist()}")
    return b


def adjacency(
    pos: np.ndarray,
    box: np.ndarray | float,
    r_c: float | None = None,
    n_c: int | None = None,
    *,
    neighbours: NeighbourList | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Interaction network ``n_ij`` of a snapshot as CSR ``(offsets, nbrs)``.

    Args:
        pos: ``(N, 3)`` positions in the box.
        box: box sides ``(3,)`` or a cube side.
        r_c: metric radius (``n_ij = 1`` iff ``r_ij < r_c``), used when ``n_c`` is
            None; default the list's ``r_cut``, or 1.2 for a bare snapshot.
        n_c: if given, topological: the ``n_c`` nearest neighbours of each bird.
        neighbours: a list current for ``pos`` (e.g. ``sim.neighbours``) to read the
            network from instead of building one: a topological table is returned as
            is, a metric list is filtered at ``r_c`` (which it must reach).

    Returns:
        Row ``i`` is ``nbrs[offsets[i]:offsets[i+1]]``, sorted.

    Raises:
        ValueError: bad shapes or radii, or a list that does not match the request
            (other ``N``, metric vs topological, ``n_c``, radius beyond the list).
    """
    p = np.ascontiguousarray(pos, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"pos: expected shape (N, 3), got {p.shape}")
    b = _box(box)
    if neighbours is not None:
        return _from_list(p, b, r_c, n_c, neighbours)
    if n_c is not None:
        return _pair(allocate(p, b, kind="topological", n_c=int(n_c)))
    r_c = DEFAULT_R_C if r_c is None else r_c
    if not 0 < r_c < 0.5 * b.min():
        raise ValueError(f"r_c={r_c}: must be in (0, min(box)/2)")
    return _pair(allocate(p, b, kind="metric", r_c=r_c))


def _pair(nl: NeighbourList) -> tuple[np.ndarray, np.ndarray]:
    return nl.offsets, nl.indices


def _from_list(
    p: np.ndarray, b: np.ndarray, r_c: float | None, n_c: int | None, nl: NeighbourList
) -> tuple[np.ndarray, np.ndarray]:
    """The network of ``p`` read from a caller's list (see :func:`adjacency`)."""
    if nl.n != len(p):
        raise ValueError(f"neighbours: list of {nl.n} birds, pos has {len(p)}")
    if nl.kind == "topological":
        if n_c is not None and int(n_c) != nl.n_c:
            raise ValueError(f"n_c={n_c}: the neighbours list holds n_c = {nl.n_c}")
        return nl.offsets, nl.indices
    if n_c is not None:
        raise ValueError(f"n_c={n_c}: the neighbours list is metric ({nl.kind!r})")
    r = nl.r_cut if r_c is None else float(r_c)
    if not 0 < r <= nl.r_list:
        raise ValueError(f"r_c={r}: must be in (0, {nl.r_list:g}], the radius the list covers")
    if nl.exact and r == nl.r_cut:
        return nl.offsets, nl.indices
    return filter_csr(p, b, nl.offsets, nl.indices, r)


def neighbour_counts(
    pos: np.ndarray,
    box: np.ndarray | float,
    r_c: float | None = None,
    *,
    neighbours: NeighbourList | None = None,
) -> np.ndarray:
    """Neighbour counts ``n_i = sum_j n_ij``, shape ``(N,)`` int (metric, ``r_c`` default 1.2).

    ``neighbours``: optional list current for ``pos`` (see :func:`adjacency`); a
    topological list gives ``n_c`` for every bird.
    """
    offsets, _ = adjacency(pos, box, r_c, neighbours=neighbours)
    return np.diff(offsets)


def neighbour_count_distribution(counts: np.ndarray, max_count: int = 40) -> np.ndarray:
    """Normalised histogram ``P(n)``, ``n = 0 .. max_count`` (last bin: ``n >= max_count``)."""
    c = np.minimum(np.asarray(counts, dtype=np.int64), max_count)
    h = np.bincount(c, minlength=max_count + 1).astype(np.float64)
    return h / max(h.sum(), 1.0)


def speed_potential(
    vel: np.ndarray, control: str, v0: np.ndarray | float = 1.0, g: float = 1.0, lam: float = 1.0
) -> np.ndarray:
    r"""Per-bird speed-control potential :math:`V(\mathbf v_i)`, shape ``(N,)``.

    linear ``g (v - v0)^2`` (eq. 4); marginal ``lam / v0^6 (v.v - v0^2)^4`` (eq. 11);
    quartic ``g / (4 v0^2) (v.v - v0^2)^2``; none 0. (``"external"`` has no potential.)
    """
    v2 = np.einsum("ij,ij->i", _vel(vel), _vel(vel))
    v0 = np.broadcast_to(np.asarray(v0, dtype=np.float64), v2.shape)
    if control == "linear":
        return g * (np.sqrt(v2) - v0) ** 2
    if control == "marginal":
        return lam / v0**6 * (v2 - v0**2) ** 4
    if control == "quartic":
        return g / (4 * v0**2) * (v2 - v0**2) ** 2
    if control == "none":
        return np.zeros_like(v2)
    raise ValueError(f"control={control!r}: no potential (one of linear, marginal, quartic, none)")


def energy(
    pos: np.ndarray,
    vel: np.ndarray,
    box: np.ndarray | float,
    *,
    J: float = 1.0,  # noqa: N803 - the paper's symbol
    r_c: float | None = None,
    n_c: int | None = None,
    control: str = "marginal",
    v0: np.ndarray | float = 1.0,
    g: float = 1.0,
    lam: float = 1.0,
    neighbours: NeighbourList | None = None,
) -> float:
    r"""Cost function of eq. (3), :math:`H = J/2 \sum_{ij} n_{ij} (v_i - v_j)^2 + \sum_i V(v_i)`.

    The double sum runs over ordered pairs, so each metric pair counts twice, as
    written in the paper. Topological ``n_ij`` (``n_c`` given, or a topological
    ``neighbours`` list) is not symmetric. ``r_c`` defaults to 1.2 (or the list's);
    ``neighbours`` is an optional list current for ``pos`` (see :func:`adjacency`).
    """
    v = _vel(vel)
    offsets, nbrs = adjacency(pos, box, r_c, n_c, neighbours=neighbours)
    rows = np.repeat(np.arange(len(v)), np.diff(offsets))
    diff = v[rows] - v[nbrs]
    align = 0.5 * J * float(np.einsum("ij,ij->", diff, diff))
    return align + float(speed_potential(v, control, v0, g, lam).sum())
