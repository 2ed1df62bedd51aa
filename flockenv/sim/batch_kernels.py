"""Numba kernels of :class:`~flockenv.sim.batch.BatchSimulation`: many flocks per call.

Layout (the flat "one buffer, per-flock offsets" layout of PufferLib and VMAS):
birds of flock ``b`` are rows ``off[b]:off[b + 1]`` of the flat ``(N_tot, 3)`` state
arrays; its per-flock scalars are row ``b`` of ``(B, ...)`` arrays; its Verlet list
is the CSR pair ``rows[off[b] + b : off[b + 1] + b + 1]`` (row starts local to its
segment) and ``nbrs[seg[b]:seg[b + 1]]`` (local bird indices, a fixed-capacity
segment); its cell table is ``table[cell_off[b]:cell_off[b + 1]]``.

Nothing of the physics is written here: each flock is advanced by the engine's own
step kernel (:func:`flockenv.sim.integrate.step_csr_serial`, which runs the
per-bird update ``_euler``, ``speed_factor`` and ``gaussian3``) on views of
its rows, and its list is rebuilt by the engine's builder
(:func:`flockenv.sim.neighbors.verlet_list_cells_serial`). A flock's trajectory
is therefore bitwise that of a :class:`~flockenv.sim.Simulation` of the same
config and seed, whatever the batch it runs in or the thread count: any sorted
candidate list covering ``r_c`` gives the same neighbour sums (the engine's
branch-free accumulation adds exact zeros for the other candidates).

The flock loop is written once and compiled multi-threaded (flocks on threads)
and single-threaded (:mod:`flockenv.sim.jit`).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
from numba import njit, prange

from flockenv.sim import cells, integrate, jit, neighbors, rng, space
from flockenv.sim.integrate import step_csr_serial
from flockenv.sim.jit import parallel_and_serial
from flockenv.sim.neighbors import (
    next_skin,
    topological_neighbours_cells_serial,
    verlet_list_cells_serial,
)


def engine_stamp() -> int:
    """A 56-bit hash of the sources of the engine modules compiled into these kernels.

    Numba's on-disk cache keys a kernel on its own file, bytecode and closure, not
    on the functions it compiles in from other modules. The kernels here carry this
    stamp as a closure variable, so an edit of the engine recompiles them; but that
    covers only code inlined into them, not the engine kernels they call as separate
    dispatchers (``step_csr_serial``, the builders), which numba links from their own
    caches. What keeps every cached kernel current is the purge at import
    (:mod:`flockenv._jit_cache`); the stamp is a second, narrower guard.
    """
    h = hashlib.sha256()
    for module in (integrate, neighbors, rng, space, cells, jit):
        h.update(Path(module.__file__).read_bytes())
    return int.from_bytes(h.digest()[:7], "little")


#: Columns of the per-flock parameter array: the fields of
#: :class:`~flockenv.sim.params.KernelParams` in the order :func:`_params_of` rebuilds
#: them (a test checks that they still are KernelParams' fields).
PARAM_FIELDS = (
    "J",
    "law",
    "g",
    "lam",
    "dt",
    "noise_std",
    "r_cut2",
    "r_list",
    "half_skin2",
    "limit2",
)
N_PARAMS = len(PARAM_FIELDS)
DT, R_LIST, HALF_SKIN2 = (PARAM_FIELDS.index(k) for k in ("dt", "r_list", "half_skin2"))


@njit(cache=True, inline="always")
def _params_of(params, b):
    # The same (float, int, float, ...) tuple Simulation passes, so the engine's
    # step kernel runs the same compiled specialisation of the physics.
    q = params[b]
    return (q[0], np.int64(q[1]), q[2], q[3], q[4], q[5], q[6], q[7], q[8], q[9])


def _make_rebuild_flock(stamp: int):
    def rebuild_flock(
        b,
        pos,
        vel,
        off,
        rows,
        nbrs,
        seg,
        ref_pos,
        ref_vbar,
        ref_step,
        step,
        box,
        params,
        ncell,
        table,
        tcount,
        cell_off,
        n_c,
        n_builds,
        skin,
    ):
        """Rebuild flock ``b``'s list at its current positions, in its segment.

        A metric flock (``n_c[b] == 0``) gets a Verlet list of radius ``r_c + skin``
        (the engine's cell-list builder), a topological one the table of its
        ``n_c[b]`` nearest neighbours (the engine's topological builder; ``ncell[b]``
        is then its search grid), valid at this step only. Row ``b`` of ``skin`` is
        ``(skin, skin_max, r_c, adaptive)``: after the flock's first build
        (``n_builds[b] > 0``) an adaptive flock's skin is
        :func:`~flockenv.sim.neighbors.next_skin` of the last list's and its lifetime
        (the rule of ``neighbour_list.update``), written with the ``R_LIST`` and
        ``HALF_SKIN2`` columns of ``params`` once the list is built.

        Returns:
            0 on success, else the number of list entries the segment lacks room for
            (nothing is written then; the caller grows the segment and retries).
        """
        if stamp < 0:  # never: only ties numba's cache to the engine's sources
            return -1
        o0, o1 = off[b], off[b + 1]
        c0, c1 = cell_off[b], cell_off[b + 1]
        p = pos[o0:o1]
        r = rows[o0 + b : o1 + b + 1]
        k = n_c[b]
        if k > 0:
            nearest = topological_neighbours_cells_serial(p, box[b], k, ncell[b])
            m = nearest.size
            if m > seg[b + 1] - seg[b]:
                return m
            for i in range(o1 - o0 + 1):  # the CSR form of a table: k entries per row
                r[i] = i * k
            nbrs[seg[b] : seg[b] + m] = nearest.reshape(m)
        else:
            sk = skin[b, 0]
            if n_builds[b] > 0 and skin[b, 3] != 0.0:
                sk = next_skin(sk, step[b] - ref_step[b], skin[b, 1], skin[b, 2])
            new_off, new_nbrs = verlet_list_cells_serial(
                p, box[b], ncell[b], table[c0:c1], tcount[c0:c1], skin[b, 2] + sk
            )
            m = new_nbrs.shape[0]
            if m > seg[b + 1] - seg[b]:
                return m  # nothing written: a retry picks the same skin
            r[:] = new_off
            nbrs[seg[b] : seg[b] + m] = new_nbrs
            skin[b, 0] = sk
            params[b, R_LIST] = skin[b, 2] + sk
            params[b, HALF_SKIN2] = (0.5 * sk) ** 2
        ref_pos[o0:o1] = p
        for a in range(3):
            ref_vbar[b, a] = vel[o0:o1, a].mean()
        ref_step[b] = step[b]
        return 0

    return njit(cache=True)(rebuild_flock)


rebuild_flock = _make_rebuild_flock(engine_stamp())


@njit(cache=True, inline="always")
def advance_flock(
    b,
    n_steps,
    pos,
    vel,
    pbuf,
    vbuf,
    v0,
    force,
    counts,
    off,
    params,
    box,
    key,
    step,
    rows,
    nbrs,
    seg,
    ref_pos,
    ref_vbar,
    ref_step,
    drift2,
    ncell,
    table,
    tcount,
    cell_off,
    n_builds,
    n_c,
    nsum,
    nsum_step,
    skin,
):
    """Up to ``n_steps`` Euler steps of flock ``b`` (the loop of ``run_metric``).

    Before each step the list is rebuilt if some bird drifted more than ``skin / 2``
    from the flock's mean motion since its build (a topological table: at every
    step, as ``Simulation`` does); then the engine's
    ``step_csr_serial`` advances the flock's rows. The state ends in
    ``pos[off[b]:off[b + 1]]`` (and ``vel``) whatever the parity of the steps done.

    If ``nsum_step[b]`` equals the flock's step counter, rows ``off[b]:off[b + 1]``
    of ``nsum`` hold the neighbour sums of the current state (written by the env's
    observation pass) and the first step takes them
    (``step_csr_serial(..., sums=)``, bitwise the same step)
    instead of summing over the list again.

    Returns:
        ``(done, n_bad, need)``: steps completed; runaway birds of the step that
        failed (0 if none); list entries the segment lacks room for (0 if none).
        The flock stops at a failed step (state left at the last good step) or
        at a rebuild that does not fit its segment.
    """
    o0, o1 = off[b], off[b + 1]
    p = _params_of(params, b)
    bx = box[b]
    P, V, PB, VB = pos[o0:o1], vel[o0:o1], pbuf[o0:o1], vbuf[o0:o1]
    v0b, fb, cb, rp = v0[o0:o1], force[o0:o1], counts[o0:o1], ref_pos[o0:o1]
    r = rows[o0 + b : o1 + b + 1]
    nb = nbrs[seg[b] : seg[b + 1]]
    done = 0
    n_bad = 0
    need = 0
    swapped = False
    given = nsum_step[b] == step[b]
    for _ in range(n_steps):
        if drift2[b] > params[b, HALF_SKIN2]:  # the list's own skin (a rebuild may change it)
            if swapped:  # the builder reads pos[o0:o1]: put the state there first
                PB[:] = P
                VB[:] = V
                P, PB = PB, P
                V, VB = VB, V
                swapped = False
            need = rebuild_flock(
                b,
                pos,
                vel,
                off,
                rows,
                nbrs,
                seg,
                ref_pos,
                ref_vbar,
                ref_step,
                step,
                box,
                params,
                ncell,
                table,
                tcount,
                cell_off,
                n_c,
                n_builds,
                skin,
            )
            if need:
                break
            drift2[b] = 0.0
            n_builds[b] += 1
        if given:  # the sums of this state, from the observation pass
            given = False
            max_d2, n_bad = step_csr_serial(
                P, V, PB, VB, r, nb, v0b, fb, cb, rp, ref_vbar[b], ref_step[b],
                key[b], step[b], bx, p, nsum[o0:o1],
            )  # fmt: skip
        else:
            max_d2, n_bad = step_csr_serial(
                P, V, PB, VB, r, nb, v0b, fb, cb, rp, ref_vbar[b], ref_step[b],
                key[b], step[b], bx, p,
            )  # fmt: skip
        if n_bad:
            break
        # A topological table is exact for the step it was built at only.
        drift2[b] = np.inf if n_c[b] > 0 else max_d2
        P, PB = PB, P
        V, VB = VB, V
        swapped = not swapped
        step[b] += 1
        done += 1
    if swapped:
        PB[:] = P
        VB[:] = V
    return done, n_bad, need


def _make_advance_all(stamp: int):
    def advance_all(
        n_steps,
        pos,
        vel,
        pbuf,
        vbuf,
        v0,
        force,
        counts,
        off,
        params,
        box,
        key,
        step,
        rows,
        nbrs,
        seg,
        ref_pos,
        ref_vbar,
        ref_step,
        drift2,
        ncell,
        table,
        tcount,
        cell_off,
        n_builds,
        n_c,
        nsum,
        nsum_step,
        skin,
        done,
        n_bad,
        need,
    ):
        """Advance flock ``b`` by ``n_steps[b]`` steps for every ``b`` (flocks on threads).

        Writes ``done``, ``n_bad`` and ``need`` per flock (see :func:`advance_flock`).
        Each flock runs on one thread, so results do not depend on the thread count.
        """
        if stamp < 0:  # never: only ties numba's cache to the engine's sources
            return
        n_flocks = off.shape[0] - 1
        for b in prange(n_flocks):
            if n_steps[b] == 0:  # e.g. the other flocks of FlockView.step
                done[b] = 0
                n_bad[b] = 0
                need[b] = 0
                continue
            d, k, m = advance_flock(
                b,
                n_steps[b],
                pos,
                vel,
                pbuf,
                vbuf,
                v0,
                force,
                counts,
                off,
                params,
                box,
                key,
                step,
                rows,
                nbrs,
                seg,
                ref_pos,
                ref_vbar,
                ref_step,
                drift2,
                ncell,
                table,
                tcount,
                cell_off,
                n_builds,
                n_c,
                nsum,
                nsum_step,
                skin,
            )
            done[b] = d
            n_bad[b] = k
            need[b] = m

    return parallel_and_serial(advance_all, "advance_all_serial")


advance_all, advance_all_serial = _make_advance_all(engine_stamp())


@njit(cache=True)
def first_mismatch(a, b):
    """Index of the first ``i`` with ``a[i] != b[i]`` (or a NaN), ``-1`` if they are equal."""
    for i in range(a.shape[0]):
        if not a[i] == b[i]:
            return i
    return -1


def _make_refresh_stale(stamp: int):
    def refresh_stale(
        flocks,
        pos,
        vel,
        off,
        rows,
        nbrs,
        seg,
        ref_pos,
        ref_vbar,
        ref_step,
        step,
        box,
        params,
        ncell,
        table,
        tcount,
        cell_off,
        n_c,
        drift2,
        n_builds,
        skin,
        need,
    ):
        """Rebuild the list of every flock in ``flocks`` that the step's rule calls stale.

        What ``BatchSimulation.neighbours(b)`` does for one flock (drift above
        ``skin / 2``, or a topological table after a step), for many flocks in one
        call: the env's observation of a batch reads every flock's list after a step.
        Writes ``need[b]`` (see :func:`rebuild_flock`; 0 when the list fits or was
        current) for each listed flock; a flock with ``need[b] > 0`` stays stale.
        """
        if stamp < 0:  # never: only ties numba's cache to the engine's sources
            return
        for q in prange(flocks.shape[0]):
            b = flocks[q]
            need[b] = 0
            if drift2[b] > params[b, HALF_SKIN2]:
                m = rebuild_flock(
                    b,
                    pos,
                    vel,
                    off,
                    rows,
                    nbrs,
                    seg,
                    ref_pos,
                    ref_vbar,
                    ref_step,
                    step,
                    box,
                    params,
                    ncell,
                    table,
                    tcount,
                    cell_off,
                    n_c,
                    n_builds,
                    skin,
                )
                if m:
                    need[b] = m
                else:
                    drift2[b] = 0.0
                    n_builds[b] += 1

    return parallel_and_serial(refresh_stale, "refresh_stale_serial")


refresh_stale, refresh_stale_serial = _make_refresh_stale(engine_stamp())
