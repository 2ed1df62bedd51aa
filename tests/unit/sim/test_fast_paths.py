"""Issue #12 fast paths: polynomial Box-Muller angle and fold-free interior rows."""

import math

import numpy as np
import pytest
from numba import njit

from flockenv.sim import SimConfig, Simulation
from flockenv.sim.integrate import (
    step_brute_metric,
    step_csr,
    step_csr_serial,
    step_given_sums,
    step_given_sums_serial,
)
from flockenv.sim.neighbors import (
    CellGeometry,
    interior_ball,
    verlet_list_brute,
    verlet_list_cells,
    verlet_list_cells_serial,
)
from flockenv.sim.neighbour_list import allocate
from flockenv.sim.rng import (
    _GOLDEN,
    _INV32,
    _INV53,
    _LOW32,
    _S11,
    _S32,
    _THREE,
    gaussian_block,
    noise_key,
    sincos2pi,
    splitmix64,
)


@njit(cache=True)
def _sincos_many(u):
    out = np.empty((u.size, 2))
    for k in range(u.size):
        out[k, 0], out[k, 1] = sincos2pi(u[k])
    return out


@njit(cache=True)
def _libm_block(key, step, n):
    """The generator with libm trigonometry (what gaussian3 did before issue #12)."""
    out = np.empty((n, 3))
    for i in range(n):
        c = (np.uint64(step) * np.uint64(n) + np.uint64(i)) * _THREE
        w0 = splitmix64(key + c * _GOLDEN)
        w1 = splitmix64(key + (c + np.uint64(1)) * _GOLDEN)
        w2 = splitmix64(key + (c + np.uint64(2)) * _GOLDEN)
        u0 = (np.float64(w0 >> _S11) + 0.5) * _INV53
        u1 = (np.float64(w1 >> _S11) + 0.5) * _INV53
        r = math.sqrt(-2.0 * math.log(u0))
        u2 = (np.float64(w2 >> _S32) + 0.5) * _INV32
        u3 = (np.float64(w2 & _LOW32) + 0.5) * _INV32
        out[i, 0] = r * math.cos(2.0 * math.pi * u1)
        out[i, 1] = r * math.sin(2.0 * math.pi * u1)
        out[i, 2] = math.sqrt(-2.0 * math.log(u2)) * math.cos(2.0 * math.pi * u3)
    return out


def test_sincos2pi_matches_libm_everywhere():
    rng = np.random.default_rng(0)
    edges = np.array([0.0, 1e-17, 0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 0.875, 1.0 - 1e-16, 1.0])
    u = np.concatenate([edges, np.nextafter(edges, 2.0), rng.random(200_000)])
    got = _sincos_many(u)
    assert np.max(np.abs(got[:, 0] - np.cos(2 * np.pi * u))) < 2e-15
    assert np.max(np.abs(got[:, 1] - np.sin(2 * np.pi * u))) < 2e-15


def test_noise_equals_the_libm_box_muller_to_rounding():
    # Same counters, same uniforms, same radii: only the last bits of the angle differ.
    key = noise_key(np.random.SeedSequence(5))
    for step in (0, 3):
        np.testing.assert_allclose(
            gaussian_block(key, step, 5000), _libm_block(key, step, 5000), rtol=0, atol=1e-14
        )


def test_interior_ball_is_a_strict_inside_test():
    box = np.array([6.0, 7.0, 8.0])
    r2 = 1.2**2
    assert interior_ball(3.0, 3.0, 3.0, *box, r2)
    for x in (1.2, 6.0 - 1.2, 1.2 + 1e-12):  # on the margin: take the fold path
        assert not interior_ball(x, 3.0, 3.0, *box, r2)
    assert interior_ball(1.2 + 1e-6, 3.0, 3.0, *box, r2)
    assert not interior_ball(3.0, 3.0, 3.0, *box, math.inf)  # topological tables
    assert not interior_ball(1.0, 1.0, 1.0, 2.0, 2.0, 2.0, r2)  # box narrower than 2 r


def _edge_positions(box, r, seed):
    """Random birds plus birds on and around the interior margin and the box faces."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.0, 1.0, size=(400, 3)) * box
    special = []
    for a in range(3):
        for x in (0.0, 1e-13, r, r - 1e-13, r + 1e-13, box[a] - r, box[a] - r + 1e-13):
            for _ in range(3):
                p = rng.uniform(0.0, 1.0, size=3) * box
                p[a] = x
                special.append(p)
    pos = np.concatenate([pos, np.array(special)])
    return np.ascontiguousarray(np.minimum(pos, np.nextafter(box, 0.0)))


@pytest.mark.parametrize("box", [(6.0, 6.0, 6.0), (9.0, 5.0, 7.0)])
def test_builder_interior_rows_equal_brute(box):
    b = np.array(box)
    pos = _edge_positions(b, 1.6, 1)
    ref = verlet_list_brute(pos, b, 1.6)
    g = CellGeometry(b, 1.6)
    for build in (verlet_list_cells, verlet_list_cells_serial):
        out = build(pos, b, g.ncell, g.table, g.tcount, 1.6)
        assert np.array_equal(out[0], ref[0]) and np.array_equal(out[1], ref[1])


@pytest.mark.parametrize("box", [(6.0, 6.0, 6.0), (9.0, 5.0, 7.0)])
def test_step_interior_rows_equal_brute_twin(box):
    # Birds exactly on the margin of the fold-free path and on the box faces: the
    # step with a Verlet list (both compilations) equals the all-pairs twin bitwise.
    cfg = SimConfig(box=tuple(int(x) for x in box), control="marginal", lam=0.5, T=0.2)
    b = np.array(box)
    pos = _edge_positions(b, cfg.r_c, 2)
    n = len(pos)
    rng = np.random.default_rng(3)
    vel = rng.normal(size=(n, 3)) * 0.3 + np.array([1.0, 0.0, 0.0])
    kp = tuple(cfg.kernel_params)
    v0, f = np.ones(n), np.zeros(n)
    key = noise_key(np.random.SeedSequence(0))
    pb, vb, cb = np.empty_like(pos), np.empty_like(vel), np.zeros(n, dtype=np.int64)
    step_brute_metric(pos, vel, pb, vb, v0, f, cb, key, 4, b, kp)
    nl = allocate(pos, b, kind="verlet", r_c=cfg.r_c, skin=cfg.skin, vel=vel, step=4)
    for kernel in (step_csr, step_csr_serial):
        pc, vc, cc = np.empty_like(pos), np.empty_like(vel), np.zeros(n, dtype=np.int64)
        kernel(pos, vel, pc, vc, nl.offsets, nl.indices, v0, f, cc, nl.ref_pos, nl.ref_vbar,
               nl.step, key, 4, b, kp)  # fmt: skip
        assert np.array_equal(cc, cb)
        assert np.array_equal(vc, vb) and np.array_equal(pc, pb)


def test_lattice_flock_fast_paths_equal_brute_over_rebuilds():
    # Lattice start (birds on the faces x = 0), a box where most rows are interior.
    cfg = SimConfig(L=8, control="marginal", T=0.05)
    ref = Simulation(cfg.replace(neighbours="brute"), seed=2).step(150)
    for nb in ("verlet", "cells"):
        sim = Simulation(cfg.replace(neighbours=nb), seed=2).step(150)
        assert np.array_equal(sim.pos, ref.pos) and np.array_equal(sim.vel, ref.vel)


def neighbour_sums_twin(pos, vel, box, r_c2):
    """``(W_x, W_y, W_z, n_i)`` per bird in plain Python: all pairs, minimum image by
    rounding, neighbours added one by one in increasing index order."""
    n = len(pos)
    out = np.zeros((n, 4))
    for i in range(n):
        d = pos - pos[i]
        d -= box * np.round(d / box)
        d2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]
        wx = wy = wz = 0.0
        cnt = 0
        for j in np.flatnonzero(d2 < r_c2):
            if j != i:
                wx += float(vel[j, 0])
                wy += float(vel[j, 1])
                wz += float(vel[j, 2])
                cnt += 1
        out[i] = (wx, wy, wz, cnt)
    return out


@pytest.mark.parametrize("box", [(4, 4, 4), (6, 3, 5)])
def test_step_from_given_sums_is_the_list_step(box):
    # The step that takes the neighbour sums of the state (computed here by a plain
    # Python twin) is bitwise the step that sums over the Verlet list itself.
    cfg = SimConfig(box=box, control="marginal", lam=0.5, T=0.2, init="random")
    sim = Simulation(cfg, seed=4).step(30)  # some disorder and a rebuilt list
    pos, vel, b = np.array(sim.pos), np.array(sim.vel), cfg.box_array
    n = len(pos)
    nl = sim.neighbours
    sums = neighbour_sums_twin(pos, vel, b, cfg.kernel_params.r_cut2)
    kp = tuple(cfg.kernel_params)
    v0, f = np.ones(n), np.zeros(n)
    key = noise_key(np.random.SeedSequence(1))
    args = (v0, f)
    ref = []
    for kernel in (step_csr, step_given_sums, step_csr_serial, step_given_sums_serial):
        pn, vn, cn = np.empty_like(pos), np.empty_like(vel), np.zeros(n, dtype=np.int64)
        if kernel in (step_csr, step_csr_serial):
            out = kernel(pos, vel, pn, vn, nl.offsets, nl.indices, *args, cn, nl.ref_pos,
                         nl.ref_vbar, nl.step, key, 30, b, kp)  # fmt: skip
        else:
            out = kernel(pos, vel, pn, vn, sums, *args, cn, nl.ref_pos, nl.ref_vbar,
                         nl.step, key, 30, b, kp)  # fmt: skip
        ref.append((out, pn, vn, cn))
    for out, pn, vn, cn in ref[1:]:
        assert out == ref[0][0]  # (max drift^2, runaway count)
        assert np.array_equal(pn, ref[0][1]) and np.array_equal(vn, ref[0][2])
        assert np.array_equal(cn, ref[0][3])
    assert np.array_equal(ref[0][3], sums[:, 3].astype(np.int64))
    # The sums are what the step reads: other sums, another step.
    bad = sums.copy()
    bad[0, 0] += 1.0
    vn = np.empty_like(vel)
    step_given_sums_serial(pos, vel, np.empty_like(pos), vn, bad, *args,
                           np.zeros(n, dtype=np.int64), nl.ref_pos, nl.ref_vbar, nl.step,
                           key, 30, b, kp)  # fmt: skip
    assert not np.array_equal(vn[0], ref[0][2][0]) and np.array_equal(vn[1:], ref[0][2][1:])
