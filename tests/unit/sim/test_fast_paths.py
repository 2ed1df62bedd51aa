"""Issue #12 fast paths: ziggurat noise, fold-free interior rows, sums handed to the step,
the cell-ordered list build with rank-sorted rows."""

import math

import numpy as np
import pytest

from flockenv.sim import SimConfig, Simulation
from flockenv.sim.integrate import (
    step_brute_metric,
    step_csr,
    step_csr_serial,
)
from flockenv.sim.neighbors import (
    RANK_SORT_MAX,
    CellGeometry,
    interior_ball,
    verlet_list_brute,
    verlet_list_cells,
    verlet_list_cells_serial,
)
from flockenv.sim.neighbour_list import allocate
from flockenv.sim.rng import ZIG_F, ZIG_RATIO, ZIG_X, gaussian_block, noise_key

MASK = (1 << 64) - 1


def _mix(x):
    """SplitMix64's finaliser on Python ints."""
    z = x & MASK
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
    return z ^ (z >> 31)


def _word(key, m):
    return _mix(int(key) + m * 0x9E3779B97F4A7C15)


def _unit(w):
    return ((w >> 11) + 0.5) / 2.0**53


def normal_twin(key, m):
    """The ziggurat normal of counter ``m`` written out in plain Python (the rule of
    :mod:`flockenv.sim.rng`, not its code): returns ``(z, extra words used)``."""
    w, t, base = _word(key, m), 0, (1 << 63) + (m << 6)
    while True:
        i, u = w & 127, 2.0 * _unit(w) - 1.0
        if abs(u) < ZIG_RATIO[i]:
            return u * ZIG_X[i], t
        if i == 0:
            while True:
                a = -math.log(_unit(_word(key, base + t))) / ZIG_X[1]
                b = -math.log(_unit(_word(key, base + t + 1)))
                t += 2
                if 2 * b > a * a:
                    return (ZIG_X[1] + a if u > 0 else -(ZIG_X[1] + a)), t
        z = u * ZIG_X[i]
        y = _unit(_word(key, base + t))
        t += 1
        if ZIG_F[i] + y * (ZIG_F[i + 1] - ZIG_F[i]) < math.exp(-0.5 * z * z):
            return z, t
        w = _word(key, base + t)
        t += 1


def test_ziggurat_tables_have_equal_layer_areas():
    # x_1 = r, x_128 = 0, x decreasing, every layer (and the base strip) of area v.
    v = 9.91256303526217e-3
    assert ZIG_X[1] == 3.442619855899 and ZIG_X[128] == 0.0
    assert np.all(np.diff(ZIG_X[1:]) < 0)
    areas = ZIG_X[1:128] * (ZIG_F[2:] - ZIG_F[1:128])
    np.testing.assert_allclose(areas, v, rtol=2e-9)
    # Base strip: rectangle [0, r] x [0, f(r)] plus the tail beyond r.
    tail = math.sqrt(math.pi / 2) * math.erfc(ZIG_X[1] / math.sqrt(2))
    assert ZIG_X[1] * ZIG_F[1] + tail == pytest.approx(v, rel=1e-9)
    assert ZIG_X[0] * ZIG_F[1] == pytest.approx(v, rel=1e-15)


def test_noise_is_the_plain_python_ziggurat_bitwise():
    # Every draw equals the twin's, including those on the rare branches (tail,
    # wedge tests, rejections), which these counters reach some hundred times.
    key = noise_key(np.random.SeedSequence(5))
    extra = 0
    for step in (0, 3):
        got = gaussian_block(key, step, 4000)
        for i in range(4000):
            for k in range(3):
                z, t = normal_twin(key, (step * 4000 + i) * 3 + k)
                extra += t > 0
                assert got[i, k] == z, (step, i, k)
    assert extra > 100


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


@pytest.mark.parametrize(
    "box, r_list",
    [
        ((3.0, 3.0, 3.0), 1.6),
        ((4.0, 4.0, 4.0), 1.6),
        ((4.0, 4.0, 4.0), 1.3),
        ((5.0, 3.0, 4.0), 1.6),
    ],
    ids=["L3", "L4", "L4-thin", "5x3x4"],
)
def test_builder_small_box_all_pairs_equal_brute(box, r_list):
    # Grids of at most 3 cells per axis: every cell neighbours every cell, so the
    # builder tests all pairs in index order (no binning, no sort). Dense flocks and
    # birds on the faces and fold thresholds, against the all-pairs twin.
    b = np.array(box)
    g = CellGeometry(b, r_list)
    assert g.tcount.min() == len(g.tcount) and np.all(g.ncell <= 3)
    rng = np.random.default_rng(7)
    for n in (2, 27, 64, 300):
        pos = np.concatenate([_edge_positions(b, r_list, 2)[:n], rng.uniform(0, 1, (n, 3)) * b])
        pos = np.ascontiguousarray(np.minimum(pos, np.nextafter(b, 0.0)))
        ref = verlet_list_brute(pos, b, r_list)
        for build in (verlet_list_cells, verlet_list_cells_serial):
            out = build(pos, b, g.ncell, g.table, g.tcount, r_list)
            assert np.array_equal(out[0], ref[0]) and np.array_equal(out[1], ref[1])


def test_builder_long_rows_equal_brute():
    # Rows on both sides of RANK_SORT_MAX (rank sort and insertion sort) and past the
    # first buffer capacity (64, doubled): the same sorted rows as the all-pairs twin.
    b = np.array([7.0, 6.0, 8.0])
    rng = np.random.default_rng(4)
    pos = np.ascontiguousarray(rng.uniform(0.0, 1.0, size=(600, 3)) * b)
    r = 2.0
    ref = verlet_list_brute(pos, b, r)
    lengths = np.diff(ref[0])
    assert lengths.min() <= RANK_SORT_MAX < lengths.max() and lengths.max() > 64
    g = CellGeometry(b, r)
    for build in (verlet_list_cells, verlet_list_cells_serial):
        out = build(pos, b, g.ncell, g.table, g.tcount, r)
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
    for kernel, given in ((step_csr, None), (step_csr, sums), (step_csr_serial, None),
                          (step_csr_serial, sums)):  # fmt: skip
        pn, vn, cn = np.empty_like(pos), np.empty_like(vel), np.zeros(n, dtype=np.int64)
        call = (pos, vel, pn, vn, nl.offsets, nl.indices, *args, cn, nl.ref_pos,
                nl.ref_vbar, nl.step, key, 30, b, kp)  # fmt: skip
        out = kernel(*call) if given is None else kernel(*call, given)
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
    step_csr_serial(pos, vel, np.empty_like(pos), vn, nl.offsets, nl.indices, *args,
                    np.zeros(n, dtype=np.int64), nl.ref_pos, nl.ref_vbar, nl.step,
                    key, 30, b, kp, bad)  # fmt: skip
    assert not np.array_equal(vn[0], ref[0][2][0]) and np.array_equal(vn[1:], ref[0][2][1:])
