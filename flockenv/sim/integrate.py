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
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from flockenv.sim.neighbors import verlet_list_cells_serial
from flockenv.sim.rng import gaussian3
from flockenv.sim.space import fold_1d, minimum_image_1d

LAW_NONE, LAW_LINEAR, LAW_MARGINAL, LAW_QUARTIC, LAW_EXTERNAL = 0, 1, 2, 3, 4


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
def _update_one(
    i,
    pos,
    vel,
    pos_new,
    vel_new,
    sx,
    sy,
    sz,
    nn,
    J,
    law,
    v0,
    g,
    lam,
    f_ext,
    dt,
    noise_std,
    key,
    step,
    box,
):
    n = pos.shape[0]
    vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
    fx = -J * (nn * vx - sx)
    fy = -J * (nn * vy - sy)
    fz = -J * (nn * vz - sz)
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    a = speed_factor(law, speed, v0[i], g, lam, f_ext[i])
    fx += a * vx
    fy += a * vy
    fz += a * vz
    z0, z1, z2 = gaussian3(key, step, i, n)
    vel_new[i, 0] = vx + dt * fx + noise_std * z0
    vel_new[i, 1] = vy + dt * fy + noise_std * z1
    vel_new[i, 2] = vz + dt * fz + noise_std * z2
    for a_ in range(3):
        x = pos[i, a_] + dt * vel[i, a_]
        # One fold suffices: |dt v| << L (checked by the stability guard).
        if x >= box[a_]:
            x -= box[a_]
        elif x < 0.0:
            x += box[a_]
            if x >= box[a_]:  # x was a tiny negative number
                x = 0.0
        pos_new[i, a_] = x


@njit(cache=True, inline="always")
def _csr_body(
    i,
    pos,
    vel,
    pos_new,
    vel_new,
    offsets,
    nbrs,
    r_cut2,
    J,
    law,
    v0,
    g,
    lam,
    f_ext,
    dt,
    noise_std,
    key,
    step,
    box,
    ref_pos,
    shift,
    counts,
):
    """Update bird ``i`` from its CSR candidates; returns its squared drift since the build."""
    bx, by, bz = box[0], box[1], box[2]
    hx, hy, hz = 0.5 * bx, 0.5 * by, 0.5 * bz
    sx = 0.0
    sy = 0.0
    sz = 0.0
    nn = 0
    xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
    for k in range(offsets[i], offsets[i + 1]):
        j = nbrs[k]
        dx = fold_1d(pos[j, 0] - xi, bx, hx)
        dy = fold_1d(pos[j, 1] - yi, by, hy)
        dz = fold_1d(pos[j, 2] - zi, bz, hz)
        # Branch-free accumulation: whether a candidate interacts is close to a coin
        # flip in a disordered flock, and mispredicted branches cost ~1.8x here.
        # Adding w * v with w = 0 leaves each sum bitwise unchanged, so the result
        # still equals the brute-force twin exactly.
        w = 1.0 if dx * dx + dy * dy + dz * dz < r_cut2 else 0.0
        sx += w * vel[j, 0]
        sy += w * vel[j, 1]
        sz += w * vel[j, 2]
        nn += int(w)
    counts[i] = nn
    _update_one(
        i,
        pos,
        vel,
        pos_new,
        vel_new,
        sx,
        sy,
        sz,
        nn,
        J,
        law,
        v0,
        g,
        lam,
        f_ext,
        dt,
        noise_std,
        key,
        step,
        box,
    )
    ex = fold_1d(pos_new[i, 0] - ref_pos[i, 0], bx, hx) - shift[0]
    ey = fold_1d(pos_new[i, 1] - ref_pos[i, 1], by, hy) - shift[1]
    ez = fold_1d(pos_new[i, 2] - ref_pos[i, 2], bz, hz) - shift[2]
    return ex * ex + ey * ey + ez * ez


@njit(cache=True, parallel=True)
def step_csr(
    pos,
    vel,
    pos_new,
    vel_new,
    offsets,
    nbrs,
    r_cut2,
    J,
    law,
    v0,
    g,
    lam,
    f_ext,
    dt,
    noise_std,
    key,
    step,
    box,
    ref_pos,
    shift,
    counts,
    limit2,
):
    """One Euler step with neighbours from a CSR candidate list (parallel over birds).

    Args:
        pos, vel: ``(N, 3)`` state at time ``t`` (read only).
        pos_new, vel_new: ``(N, 3)`` output buffers for ``t + dt``.
        offsets, nbrs: CSR candidates, each row sorted (see :mod:`neighbors`).
        r_cut2: squared interaction radius; candidates farther are skipped
            (``inf`` for topological tables, where every entry interacts).
        J, law, g, lam, dt, noise_std: parameters (``noise_std = sqrt(2 T dt)``).
        v0: ``(N,)`` reference speeds. f_ext: ``(N,)`` external scalar forces.
        key, step: noise stream key and global step counter.
        box: ``(3,)`` box sides.
        ref_pos: ``(N, 3)`` positions when the Verlet list was built.
        shift: ``(3,)`` expected common displacement since the build (co-moving frame).
        counts: ``(N,)`` int64 output: interacting neighbours ``n_i`` of each bird.
        limit2: squared speed above which a bird counts as a runaway.

    Returns:
        ``(max_rel_disp2, n_bad)``: the largest squared displacement since the build
        relative to ``shift`` (for the rebuild rule) and the number of birds whose
        new speed is not finite or exceeds the limit.
    """
    n = pos.shape[0]
    max_d2 = 0.0
    n_bad = 0
    for i in prange(n):
        d2 = _csr_body(
            i,
            pos,
            vel,
            pos_new,
            vel_new,
            offsets,
            nbrs,
            r_cut2,
            J,
            law,
            v0,
            g,
            lam,
            f_ext,
            dt,
            noise_std,
            key,
            step,
            box,
            ref_pos,
            shift,
            counts,
        )
        max_d2 = max(max_d2, d2)
        s2 = vel_new[i, 0] ** 2 + vel_new[i, 1] ** 2 + vel_new[i, 2] ** 2
        if not s2 < limit2:  # also true for NaN
            n_bad += 1
    return max_d2, n_bad


@njit(cache=True)
def run_metric_serial(
    n_steps,
    pos,
    vel,
    pos_buf,
    vel_buf,
    r_c,
    skin,
    J,
    law,
    v0,
    g,
    lam,
    f_ext,
    dt,
    noise_std,
    key,
    step0,
    box,
    counts,
    limit2,
    ncell,
    table,
    tcount,
):
    """``n_steps`` metric Verlet-list steps in one single-threaded call (small flocks).

    Same physics and bitwise the same trajectory as repeated :func:`step_csr`;
    it exists because for a few hundred birds the per-call overhead of Python
    and of starting threads exceeds the work. The Verlet list is rebuilt at the
    start and whenever a bird drifted more than ``skin / 2`` from the flock.

    Returns:
        ``(pos, vel, pos_buf, vel_buf, done, n_bad)``: the current state arrays
        (buffers are swapped internally), the number of completed steps and the
        runaway count of the failed step (0 if all steps completed).
    """
    n = pos.shape[0]
    r_list = r_c + skin
    r_cut2 = r_c * r_c
    half_skin2 = 0.25 * skin * skin
    shift = np.zeros(3)
    ref_pos = pos.copy()
    ref_step = step0
    vbar = np.zeros(3)
    offsets, nbrs = verlet_list_cells_serial(pos, box, ncell, table, tcount, r_list)
    rebuild = False
    for a in range(3):
        vbar[a] = vel[:, a].mean()
    for s in range(n_steps):
        step = step0 + s
        if rebuild:
            offsets, nbrs = verlet_list_cells_serial(pos, box, ncell, table, tcount, r_list)
            ref_pos[:] = pos
            ref_step = step
            for a in range(3):
                vbar[a] = vel[:, a].mean()
        for a in range(3):
            shift[a] = (step + 1 - ref_step) * dt * vbar[a]
        max_d2 = 0.0
        n_bad = 0
        for i in range(n):
            d2 = _csr_body(
                i,
                pos,
                vel,
                pos_buf,
                vel_buf,
                offsets,
                nbrs,
                r_cut2,
                J,
                law,
                v0,
                g,
                lam,
                f_ext,
                dt,
                noise_std,
                key,
                step,
                box,
                ref_pos,
                shift,
                counts,
            )
            max_d2 = max(max_d2, d2)
            s2 = vel_buf[i, 0] ** 2 + vel_buf[i, 1] ** 2 + vel_buf[i, 2] ** 2
            if not s2 < limit2:
                n_bad += 1
        if n_bad:
            return pos, vel, pos_buf, vel_buf, s, n_bad
        rebuild = max_d2 > half_skin2
        pos, pos_buf = pos_buf, pos
        vel, vel_buf = vel_buf, vel
    return pos, vel, pos_buf, vel_buf, n_steps, 0


@njit(cache=True)
def step_brute_metric(
    pos,
    vel,
    pos_new,
    vel_new,
    r_cut2,
    J,
    law,
    v0,
    g,
    lam,
    f_ext,
    dt,
    noise_std,
    key,
    step,
    box,
    counts,
):
    """Brute-force twin of :func:`step_csr` for metric neighbours (all pairs, serial).

    Same arguments as :func:`step_csr` without the list and rebuild bookkeeping.
    Neighbours are visited in increasing index order, like the sorted lists, so
    the result is bitwise identical to the fast path.
    """
    n = pos.shape[0]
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
        _update_one(
            i,
            pos,
            vel,
            pos_new,
            vel_new,
            sx,
            sy,
            sz,
            nn,
            J,
            law,
            v0,
            g,
            lam,
            f_ext,
            dt,
            noise_std,
            key,
            step,
            box,
        )


@njit(cache=True)
def count_bad(vel: np.ndarray, limit2: float) -> int:
    """Number of birds whose speed is not finite or above ``sqrt(limit2)``."""
    bad = 0
    for i in range(vel.shape[0]):
        s2 = vel[i, 0] ** 2 + vel[i, 1] ** 2 + vel[i, 2] ** 2
        if not s2 < limit2:
            bad += 1
    return bad
