r"""Euler step of the SPP flock (paper, Methods, eq. 18) as fused numba kernels.

.. math::

    \mathbf v_i(t+\Delta t) &= \mathbf v_i + \Delta t\,[\mathbf F^{int}_i + \mathbf F^{sc}_i]
        + \sqrt{2T\Delta t}\,\boldsymbol\zeta_i, \qquad \boldsymbol\zeta_i\sim N(0,1)^3 \\
    \mathbf x_i(t+\Delta t) &= \mathbf x_i + \Delta t\,\mathbf v_i(t) \\
    \mathbf F^{int}_i &= -J \sum_j n_{ij} (\mathbf v_i - \mathbf v_j)
        = -J\,(n_i \mathbf v_i - \textstyle\sum_{j\in\partial i} \mathbf v_j)

Both updates use the velocities at time ``t`` (Itô/forward Euler); forces are
evaluated on the old configuration. The noise per component has variance
``2 T dt`` (the paper's ``2 d T dt`` is the variance of the 3-vector).

Speed control ``F_sc = a_i v_i`` with the scalar factor ``a_i`` of
:func:`speed_factor` (``law`` codes in :data:`flockenv.sim.config.CONTROL_CODE`).

Layout: the per-bird update (:func:`_euler`, scalars in and out) and the step over
all birds (:func:`step_csr`) are written once; ``step_csr`` is compiled
multi-threaded and ``step_csr_serial`` single-threaded from the same body
(:mod:`flockenv.sim.jit`), and the driver :func:`run_metric` loops over either in one
numba call; given neighbour sums computed beforehand (``sums=``), the step skips its
pass over the list. The run's scalars arrive as one
:class:`~flockenv.sim.params.KernelParams` tuple (``SimConfig.kernel_params``); the
neighbour list is the caller's (:class:`~flockenv.sim.neighbour_list.NeighbourList`,
owned by the simulation). :func:`step_brute_metric` is the independent all-pairs twin.

Speed: rows of birds whose ``r_c``-ball lies inside the box
(:func:`~flockenv.sim.neighbors.interior_ball`; ~80 % of them at L = 32) skip the
periodic fold of every candidate, which is exact bitwise (see ``step_csr``);
candidates are read at unsigned flat offsets; the noise is a ziggurat
(:mod:`flockenv.sim.rng`); and the per-bird helpers take scalars only, so the
single-threaded compilation pays no reference counting per bird. Measured against
the engine before the issue (``benchmarks/bench_sim.py``; the baseline is flockenv at
the revision pinned in ``benchmarks/baseline.py``, checked out from git for the run).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from flockenv.sim.jit import parallel_and_serial
from flockenv.sim.neighbors import (
    fold_axes,
    interior_ball,
    next_skin,
    verlet_list_cells,
    verlet_list_cells_serial,
)
from flockenv.sim.rng import gaussian3
from flockenv.sim.space import fold_1d, fold_side, minimum_image_1d

LAW_NONE, LAW_LINEAR, LAW_MARGINAL, LAW_QUARTIC, LAW_EXTERNAL = 0, 1, 2, 3, 4
_ONE_U, _TWO_U, _THREE_U = np.uint64(1), np.uint64(2), np.uint64(3)


@njit(cache=True, inline="always")
def speed_factor(law: int, speed: float, v0: float, g: float, lam: float, f_ext: float) -> float:
    """Scalar ``a`` such that the speed-control force is ``F_sc = a v``.

    Args:
        law: 0 none, 1 linear, 2 marginal, 3 quartic, 4 external.
        speed: ``|v|``.
        v0: the bird's reference speed.
        g: linear/quartic stiffness.
        lam: marginal amplitude.
        f_ext: external scalar force along ``v_hat`` (law 4 only).

    Returns:
        linear ``2 g (v0 - |v|) / |v|``; marginal ``8 lam / v0^6 (v0^2 - v^2)^3``;
        quartic ``g / v0^2 (v0^2 - v^2)``; external ``f_ext / |v|``; none 0. A bird
        at exactly zero speed has no direction: the linear and external laws give 0.
    """
    if law == LAW_LINEAR:
        if speed > 0.0:
            return 2.0 * g * (v0 - speed) / speed
        return 0.0
    if law == LAW_MARGINAL:
        d = v0 * v0 - speed * speed
        v02 = v0 * v0
        return 8.0 * lam / (v02 * v02 * v02) * d * d * d
    if law == LAW_QUARTIC:
        return g / (v0 * v0) * (v0 * v0 - speed * speed)
    if law == LAW_EXTERNAL:
        if speed > 0.0:
            return f_ext / speed
        return 0.0
    return 0.0


@njit(cache=True, inline="always")
def _wrap(x: float, length: float) -> float:
    """A coordinate after one Euler move, folded back into ``[0, L)``."""
    # One fold suffices: |dt v| << L (checked by the stability guard).
    if x >= length:
        x -= length
    elif x < 0.0:
        x += length
        if x >= length:  # x was a tiny negative number
            x = 0.0
    return x


@njit(cache=True, inline="always")
def _euler(i, n, vx, vy, vz, x, y, z, sx, sy, sz, nn, v0i, fi, key, step, bx, by, bz, p):
    """Euler update of bird ``i`` from its neighbour sums ``(sx, sy, sz)`` and count ``nn``.

    ``F_int = -J (nn v_i - sum_j v_j)``, ``F_sc = a v_i``; the new velocity adds the
    counter-based noise of ``(key, step, i)`` (``n`` birds), the new position uses the
    old velocity. Scalars in, scalars out: the step kernels store the results. (An
    inlined helper taking arrays costs a reference-count increment and decrement of
    each array per call in the single-threaded compilations, which made them ~3x
    slower than the threaded ones.)

    Returns:
        ``(vx', vy', vz', x', y', z')``.
    """
    J, law, g, lam, dt, noise_std, r_cut2, r_list, half_skin2, limit2 = p  # KernelParams order
    fx = -J * (nn * vx - sx)
    fy = -J * (nn * vy - sy)
    fz = -J * (nn * vz - sz)
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    a = speed_factor(law, speed, v0i, g, lam, fi)
    fx += a * vx
    fy += a * vy
    fz += a * vz
    z0, z1, z2 = gaussian3(key, step, i, n)
    return (
        vx + dt * fx + noise_std * z0,
        vy + dt * fy + noise_std * z1,
        vz + dt * fz + noise_std * z2,
        _wrap(x + dt * vx, bx),
        _wrap(y + dt * vy, by),
        _wrap(z + dt * vz, bz),
    )


@njit(cache=True, inline="always")
def _drift_sq(x, y, z, rx, ry, rz, cx, cy, cz, bx, by, bz):
    """Squared displacement from ``(rx, ry, rz)`` (at the list build) less ``(cx, cy, cz)``."""
    ex = fold_1d(x - rx, bx, 0.5 * bx) - cx
    ey = fold_1d(y - ry, by, 0.5 * by) - cy
    ez = fold_1d(z - rz, bz, 0.5 * bz) - cz
    return ex * ex + ey * ey + ez * ez


def step_csr(
    pos,
    vel,
    pos_new,
    vel_new,
    offsets,
    nbrs,
    v0,
    f_ext,
    counts,
    ref_pos,
    ref_vbar,
    ref_step,
    key,
    step,
    box,
    p,
    sums=None,
):
    """One Euler step with neighbours from a CSR candidate list (or sums given).

    Written once, compiled twice (:mod:`flockenv.sim.jit`): ``step_csr`` runs the
    birds on threads, ``step_csr_serial`` on one (small flocks, one numba thread, and
    the batch kernels). Both give bitwise the same result.

    Args:
        pos, vel: ``(N, 3)`` state at time ``t`` (read only).
        pos_new, vel_new: ``(N, 3)`` output buffers for ``t + dt``.
        offsets, nbrs: CSR candidates, each row sorted (a
            :class:`~flockenv.sim.neighbour_list.NeighbourList`); candidates farther
            than ``sqrt(r_cut2)`` are skipped (``inf`` for topological tables).
        v0: ``(N,)`` reference speeds. f_ext: ``(N,)`` external scalar forces.
        counts: ``(N,)`` int64 output: interacting neighbours ``n_i`` of each bird.
        ref_pos: ``(N, 3)`` positions when the list was built.
        ref_vbar, ref_step: mean velocity and step counter at the build; the drift is
            measured relative to ``shift = (step + 1 - ref_step) dt ref_vbar``, the
            flock's expected common displacement (co-moving frame: a polarised flock
            translating as a whole does not force rebuilds).
        key, step: noise stream key and global step counter.
        box: ``(3,)`` box sides.
        p: :class:`~flockenv.sim.params.KernelParams` or the plain tuple of its
            values in field order (what the simulation passes: numba types a plain
            tuple ~1 us faster per call); unpacked by position.
        sums: ``None`` (the step sums over the list), or ``(N, 4)`` float64 with row
            ``i`` = ``(W_x, W_y, W_z, n_i)``, ``W_i = sum_j n_ij v_j``, of the state
            ``(pos, vel)``: the sums an observation of this state already made (the
            env's local features add the same neighbours in the same increasing
            ``j`` order, in one pass over the same list), which a collector that
            observes every step hands over instead of letting the step compute them
            again (:class:`~flockenv.sim.BatchSimulation` keeps them per flock, valid
            for one step counter; the caller guarantees they belong to the state).
            The result is bitwise the same: the list pass's branch-free
            accumulation adds exact zeros for the candidates that do not interact.
            (A compile-time choice: ``sums is None`` is resolved per specialisation.)

    Returns:
        ``(max_rel_disp2, n_bad)``: the largest squared displacement since the build
        relative to ``shift`` (for the rebuild rule) and the number of birds whose
        new speed is not finite or exceeds ``sqrt(limit2)``.
    """
    n = pos.shape[0]
    max_d2 = 0.0
    n_bad = 0
    J, law, g, lam, dt, noise_std, r_cut2, r_list, half_skin2, limit2 = p  # KernelParams order
    bx, by, bz = box[0], box[1], box[2]
    # Scalars, not a (3,) array: a heap allocation per call shows at N = 27.
    elapsed = (step + 1 - ref_step) * dt
    cx, cy, cz = elapsed * ref_vbar[0], elapsed * ref_vbar[1], elapsed * ref_vbar[2]
    # Candidates are read from the flat arrays at an unsigned offset 3 j: no stride
    # multiply and no negative-index wrap per access (1.4x on the loop, N = 32768); the
    # list itself at an unsigned k, which drops the wrap test of nbrs[k] (4 of the
    # interior loop's 30 instructions; 1.05-1.09x on the engine, in-process A/B).
    pf = pos.ravel()  # views of C-contiguous arrays (a copy otherwise: same values)
    vf = vel.ravel()
    for i in prange(n):
        sx = 0.0
        sy = 0.0
        sz = 0.0
        cnt = 0.0
        xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
        if sums is not None:
            sx, sy, sz, cnt = sums[i, 0], sums[i, 1], sums[i, 2], sums[i, 3]
        elif interior_ball(xi, yi, zi, bx, by, bz, r_cut2):
            # The ball of radius r_c around i lies inside the box: a neighbour closer
            # than r_c has the raw difference as its minimum image (bitwise), and a
            # farther one has a raw distance >= its minimum-image one, so it does not
            # interact either. Skipping the fold makes the loop ~1.5x faster.
            for k in range(offsets[i], offsets[i + 1]):
                j3 = _THREE_U * np.uint64(nbrs[np.uint64(k)])
                dx = pf[j3] - xi
                dy = pf[j3 + _ONE_U] - yi
                dz = pf[j3 + _TWO_U] - zi
                w = 1.0 if dx * dx + dy * dy + dz * dz < r_cut2 else 0.0
                sx += w * vf[j3]
                sy += w * vf[j3 + _ONE_U]
                sz += w * vf[j3 + _TWO_U]
                cnt += w
        else:
            # Every axis folds, each in the one direction this bird's position allows
            # (fold_side: one comparison per axis and candidate). Folding only the
            # axes whose faces the ball crosses (fold_flags, as the list builder
            # does) was no faster at N = 32768 and 1.04-1.16x slower per batched
            # step at N = 27 / 64, where the per-bird flag patterns mispredict.
            fold_x, fold_y, fold_z = fold_side(xi, bx), fold_side(yi, by), fold_side(zi, bz)
            for k in range(offsets[i], offsets[i + 1]):
                j3 = _THREE_U * np.uint64(nbrs[np.uint64(k)])
                dx, dy, dz = fold_axes(
                    pf[j3] - xi, pf[j3 + _ONE_U] - yi, pf[j3 + _TWO_U] - zi,
                    fold_x, fold_y, fold_z, bx, by, bz,
                )  # fmt: skip
                # Branch-free accumulation: whether a candidate interacts is close to
                # a coin flip in a disordered flock, and mispredicted branches cost
                # ~1.8x here. Adding w * v with w = 0 leaves each sum bitwise
                # unchanged, so the result still equals the brute-force twin exactly.
                w = 1.0 if dx * dx + dy * dy + dz * dz < r_cut2 else 0.0
                sx += w * vf[j3]
                sy += w * vf[j3 + _ONE_U]
                sz += w * vf[j3 + _TWO_U]
                cnt += w  # an exact count: small integers are exact in float64
        nn = int(cnt)
        counts[i] = nn
        ux, uy, uz, x1, y1, z1 = _euler(
            i, n, vel[i, 0], vel[i, 1], vel[i, 2], xi, yi, zi, sx, sy, sz, nn,
            v0[i], f_ext[i], key, step, bx, by, bz, p,
        )  # fmt: skip
        vel_new[i, 0] = ux
        vel_new[i, 1] = uy
        vel_new[i, 2] = uz
        pos_new[i, 0] = x1
        pos_new[i, 1] = y1
        pos_new[i, 2] = z1
        d2 = _drift_sq(
            x1, y1, z1, ref_pos[i, 0], ref_pos[i, 1], ref_pos[i, 2], cx, cy, cz, bx, by, bz
        )
        max_d2 = max(max_d2, d2)
        s2 = ux**2 + uy**2 + uz**2
        if not s2 < limit2:  # also true for NaN
            n_bad += 1
    return max_d2, n_bad


step_csr, step_csr_serial = parallel_and_serial(step_csr, "step_csr_serial")


@njit(cache=True)
def run_metric(
    n_steps,
    pos,
    vel,
    pos_buf,
    vel_buf,
    v0,
    f_ext,
    counts,
    key,
    step0,
    box,
    p,
    offsets,
    nbrs,
    ref_pos,
    ref_vbar,
    ref_step,
    ncell,
    table,
    tcount,
    skin,
    skin_max,
    adaptive_skin,
    r_c,
    threaded=False,
):
    """``n_steps`` metric Verlet-list steps in one numba call.

    Each step is :func:`step_csr_serial` (one thread) or, if ``threaded``,
    :func:`step_csr` (birds on threads), and list rebuilds use the matching builder;
    both give bitwise the same step and list, so the trajectory is bitwise that of
    repeated per-step calls whatever ``threaded`` and the thread count. The driver
    exists because a Python call per step costs more than the step for a few tens of
    birds and a tenth or more of it at N = 1024 (``benchmarks/bench_engine_rev.py``);
    :meth:`flockenv.sim.Simulation.step` runs every metric Verlet flock's step batches
    through it. It continues the simulation's Verlet list (valid for ``pos`` on entry)
    and rebuilds it whenever a bird drifted more than ``skin / 2`` (the list's own
    skin) from the flock's mean motion, as the per-step path does, with the skin
    :func:`~flockenv.sim.neighbors.next_skin` picks if ``adaptive_skin`` (the same
    rule as :func:`flockenv.sim.neighbour_list.update`).

    Args:
        n_steps: steps to run.
        pos, vel, pos_buf, vel_buf: state and output buffers (swapped internally).
        v0, f_ext, counts, key, step0, box, p: as for :func:`step_csr` (``step0``:
            step counter of ``pos``).
        offsets, nbrs, ref_pos, ref_vbar, ref_step: the current Verlet list
            (:class:`~flockenv.sim.neighbour_list.NeighbourList` fields).
        ncell, table, tcount: its cell geometry (radius ``r_c + skin_max``).
        skin, skin_max, adaptive_skin, r_c: the list's skin, the largest one, whether
            rebuilds pick theirs, and the interaction radius.
        threaded: step and rebuild on numba's threads (large flocks) instead of one
            thread.

    Returns:
        ``(pos, vel, pos_buf, vel_buf, done, n_bad, offsets, nbrs, ref_pos, ref_vbar,
        ref_step, drift2, n_builds, skin)``: the state arrays, the completed steps, the
        runaway count of the failed step (0 if all completed), the list now held,
        the squared drift of the returned ``pos`` relative to it, how many lists
        were built, and the skin of the list held.
    """
    J, law, g, lam, dt, noise_std, r_cut2, r_list, half_skin2, limit2 = p  # KernelParams order
    half_skin2 = (0.5 * skin) ** 2  # the list's own, as NeighbourList.half_skin2
    drift2 = 0.0  # of the current pos: the list is valid for it on entry
    n_builds = 0
    rebuild = False
    for s in range(n_steps):
        step = step0 + s
        if rebuild:
            if adaptive_skin:
                skin = next_skin(skin, step - ref_step, skin_max, r_c)
                half_skin2 = (0.5 * skin) ** 2
            if threaded:
                offsets, nbrs = verlet_list_cells(pos, box, ncell, table, tcount, r_c + skin)
            else:
                offsets, nbrs = verlet_list_cells_serial(pos, box, ncell, table, tcount, r_c + skin)
            # Fresh arrays, never written in place: the previous list may be lent out.
            ref_pos = pos.copy()
            ref_vbar = np.empty(3)
            for a in range(3):
                ref_vbar[a] = vel[:, a].mean()
            ref_step = step
            n_builds += 1
            drift2 = 0.0
        if threaded:
            max_d2, n_bad = step_csr(
                pos, vel, pos_buf, vel_buf, offsets, nbrs, v0, f_ext, counts,
                ref_pos, ref_vbar, ref_step, key, step, box, p,
            )  # fmt: skip
        else:
            max_d2, n_bad = step_csr_serial(
                pos, vel, pos_buf, vel_buf, offsets, nbrs, v0, f_ext, counts,
                ref_pos, ref_vbar, ref_step, key, step, box, p,
            )  # fmt: skip
        if n_bad:
            return (
                pos, vel, pos_buf, vel_buf, s, n_bad,
                offsets, nbrs, ref_pos, ref_vbar, ref_step, drift2, n_builds, skin,
            )  # fmt: skip
        drift2 = max_d2
        rebuild = max_d2 > half_skin2
        pos, pos_buf = pos_buf, pos
        vel, vel_buf = vel_buf, vel
    return (
        pos, vel, pos_buf, vel_buf, n_steps, 0,
        offsets, nbrs, ref_pos, ref_vbar, ref_step, drift2, n_builds, skin,
    )  # fmt: skip


@njit(cache=True)
def step_brute_metric(pos, vel, pos_new, vel_new, v0, f_ext, counts, key, step, box, p):
    """Brute-force twin of :func:`step_csr` for metric neighbours (all pairs, serial).

    Same arguments as :func:`step_csr` without the list and rebuild bookkeeping.
    Neighbours are visited in increasing index order, like the sorted lists, so
    the result is bitwise identical to the fast path.
    """
    n = pos.shape[0]
    J, law, g, lam, dt, noise_std, r_cut2, r_list, half_skin2, limit2 = p  # KernelParams order
    for i in range(n):
        sx = 0.0
        sy = 0.0
        sz = 0.0
        nn = 0
        for j in range(n):
            if j == i:
                continue
            # General minimum image (division + rounding): an independent
            # implementation from the fast path's fold_1d.
            dx = minimum_image_1d(pos[j, 0] - pos[i, 0], box[0])
            dy = minimum_image_1d(pos[j, 1] - pos[i, 1], box[1])
            dz = minimum_image_1d(pos[j, 2] - pos[i, 2], box[2])
            if dx * dx + dy * dy + dz * dz < r_cut2:
                sx += vel[j, 0]
                sy += vel[j, 1]
                sz += vel[j, 2]
                nn += 1
        counts[i] = nn
        ux, uy, uz, x1, y1, z1 = _euler(
            i, n, vel[i, 0], vel[i, 1], vel[i, 2], pos[i, 0], pos[i, 1], pos[i, 2],
            sx, sy, sz, nn, v0[i], f_ext[i], key, step, box[0], box[1], box[2], p,
        )  # fmt: skip
        vel_new[i, 0] = ux
        vel_new[i, 1] = uy
        vel_new[i, 2] = uz
        pos_new[i, 0] = x1
        pos_new[i, 1] = y1
        pos_new[i, 2] = z1


@njit(cache=True)
def count_bad(vel: np.ndarray, limit2: float) -> int:
    """Number of birds whose speed is not finite or above ``sqrt(limit2)``."""
    bad = 0
    for i in range(vel.shape[0]):
        s2 = vel[i, 0] ** 2 + vel[i, 1] ** 2 + vel[i, 2] ** 2
        if not s2 < limit2:
            bad += 1
    return bad


def __getattr__(name: str):
    # run_metric_serial was renamed run_metric when the driver learned to run threaded
    # (its default, threaded=False, is the old driver); the old name works for one
    # release.
    if name == "run_metric_serial":
        import warnings

        warnings.warn(
            "flockenv.sim.integrate.run_metric_serial is renamed run_metric (same "
            "arguments; threaded=False is the single-threaded driver); the old name "
            "goes in the next release",
            DeprecationWarning,
            stacklevel=2,
        )
        return run_metric
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
