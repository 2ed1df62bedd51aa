"""Adaptive Verlet skin: the rule (next_skin), and that it changes cost, never results."""

import math

import numpy as np
import pytest

import flockenv.sim.simulation as simmod
from flockenv.sim import BatchSimulation, ConfigError, SimConfig, Simulation
from flockenv.sim.neighbors import (
    SKIN_BUILD_COST,
    SKIN_MIN_FRACTION,
    CellGeometry,
    next_skin,
    verlet_list_brute,
)

R_C = 1.2


def cost(s, u, r_c=R_C):
    """next_skin's model: list volume times (1 + build share), per bird and step."""
    return (r_c + s) ** 3 * (1.0 + SKIN_BUILD_COST * 2.0 * u / s)


@pytest.mark.parametrize("skin, lifetime", [(0.4, 67), (0.15, 29), (0.25, 13), (0.1, 21)])
def test_next_skin_minimises_its_cost_model(skin, lifetime):
    # Interior optimum: the returned skin is the grid minimum of the model to the
    # grid's resolution, and the model's derivative vanishes there.
    s = next_skin(skin, lifetime, 0.4, R_C)
    u = 0.5 * skin / lifetime
    grid = np.linspace(0.4 / 16, 0.4, 40001)
    best = grid[np.argmin(cost(grid, u))]
    assert abs(s - best) <= grid[1] - grid[0]
    h = 1e-7
    assert abs(cost(s + h, u) - cost(s - h, u)) / (2 * h) < 1e-6 * cost(s, u)


def test_next_skin_bounds_and_monotonicity():
    skins = [next_skin(0.4, t, 0.4, R_C) for t in (1, 2, 5, 10, 20, 50, 100, 1000, 10**6)]
    # A list that lasted longer (slower drift) gets a thinner or equal skin.
    assert all(a >= b for a, b in zip(skins, skins[1:], strict=False))
    assert skins[0] == 0.4  # fast drift: the cap
    assert skins[-1] == 0.4 * SKIN_MIN_FRACTION  # a frozen flock: the floor
    assert all(0.4 * SKIN_MIN_FRACTION <= s <= 0.4 for s in skins)
    # At least 4u: the next list lasts at least two steps at the same drift rate.
    for t in (1, 2, 3, 5):
        assert next_skin(0.05, t, 0.4, R_C) >= 4 * 0.5 * 0.05 / t - 1e-15
    assert next_skin(0.2, 0, 0.4, R_C) == 0.4  # unknown lifetime: the largest skin
    # Without the cap the formula stays below its fast-drift limit r_c / 2.
    for skin in (0.1, 0.15, 0.2):
        s = next_skin(skin, 1, 4.0, R_C)  # floor 4 / 16 = 0.25, below s
        assert 4 * 0.5 * skin < s < 0.5 * R_C
        ku = SKIN_BUILD_COST * 0.5 * skin
        assert math.isclose(s, (math.sqrt(16 * ku**2 + 24 * ku * R_C) - 4 * ku) / 6)


def run(cfg, steps, serial_max=None, chunk=None):
    old = simmod.SERIAL_MAX_N
    if serial_max is not None:
        simmod.SERIAL_MAX_N = serial_max
    try:
        sim = Simulation(cfg, seed=5)
        skins = set()
        for _ in range(steps // (chunk or steps)):
            sim.step(chunk or steps)
            skins.add(sim.neighbours.skin)
    finally:
        simmod.SERIAL_MAX_N = old
    return sim, skins


@pytest.mark.parametrize(
    "cfg, serial_max",
    [
        (SimConfig(L=6, control="marginal", T=0.05), 0),  # per-step path
        (SimConfig(L=3, control="marginal", T=0.05), 10**9),  # single-threaded driver
        (SimConfig(box=(8, 4, 4), control="linear", g=0.5, T=0.2, init="random"), 0),
    ],
    ids=["per-step", "driver", "random-start"],
)
def test_adaptive_skin_changes_the_lists_not_the_trajectory(cfg, serial_max):
    fixed, fixed_skins = run(cfg.replace(adaptive_skin=False), 400, serial_max, chunk=20)
    adapt, skins = run(cfg, 400, serial_max, chunk=20)
    assert np.array_equal(adapt.pos, fixed.pos) and np.array_equal(adapt.vel, fixed.vel)
    assert np.array_equal(adapt.neighbour_counts, fixed.neighbour_counts)
    assert fixed_skins == {cfg.skin}
    assert len(skins) > 1 and min(skins) < cfg.skin and max(skins) <= cfg.skin
    # The list the run holds still covers every pair within its own radius, and its
    # radius fits its skin.
    nl = adapt.neighbours
    assert nl.r_list == nl.r_cut + nl.skin and nl.skin_max == cfg.skin
    assert nl.half_skin2 == (0.5 * nl.skin) ** 2
    ref = verlet_list_brute(np.array(nl.ref_pos), adapt.box, nl.r_list)
    assert np.array_equal(nl.offsets, ref[0]) and np.array_equal(nl.indices, ref[1])
    fresh = verlet_list_brute(np.array(adapt.pos), adapt.box, nl.r_cut)
    got = adapt.adjacency()
    assert np.array_equal(got[0], fresh[0]) and np.array_equal(got[1], fresh[1])


@pytest.mark.parametrize("L", [3, 6])
def test_batch_flock_picks_the_skins_of_its_simulation(L):
    # Same rule, same inputs: a flock of a batch rebuilds at the same steps with the
    # same skins as the same flock stepped alone (per-step path and driver alike).
    cfgs = [SimConfig(L=L, control="marginal", T=0.05), SimConfig(L=4, T=0.1, init="random")]
    batch = BatchSimulation(cfgs, seeds=[5, 6])
    sims = [Simulation(c, seed=s) for c, s in zip(cfgs, (5, 6), strict=True)]
    seen = set()
    for _ in range(30):
        batch.step(10)
        for b, sim in enumerate(sims):
            sim.step(10)
            nb, ns = batch.neighbours(b), sim.neighbours
            assert nb.skin == ns.skin and nb.r_list == ns.r_list, b
            assert batch.n_rebuilds(b) == sim.n_rebuilds, b
            seen.add(nb.skin)
    assert len(seen) > 2
    for b, sim in enumerate(sims):
        assert np.array_equal(batch.vel(b), sim.vel)


def test_adaptive_skin_config_and_grid_errors():
    with pytest.raises(ConfigError, match="adaptive_skin"):
        SimConfig(adaptive_skin="yes")
    geom = CellGeometry(np.full(3, 8.0), 1.6)
    pos = np.random.default_rng(0).random((512, 3)) * 8.0
    with pytest.raises(ValueError, match="r_list"):
        geom.verlet(pos, r_list=1.7)
    a = geom.verlet(pos, r_list=1.3)  # a smaller radius on the same grid: exact
    b = verlet_list_brute(pos, np.full(3, 8.0), 1.3)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_result_identities_leave_out_the_speed_only_switch():
    # Result files, sweep stores and snapshot caches name a run by its physics: the
    # switch changes no trajectory, so runs of either setting (and of versions before
    # it existed) keep one identity.
    from flockenv.env.snapshots import snapshot_key
    from flockenv.simulate import RunConfig, default_output
    from flockenv.sweep.grid import run_id

    a = SimConfig(L=4, T=0.1)
    b = a.replace(adaptive_skin=False)
    assert "adaptive_skin" in a.to_dict() and "adaptive_skin" not in a.identity_dict()
    assert a.identity_dict() == b.identity_dict()
    run = RunConfig()
    assert run_id(a, run) == run_id(b, run) and default_output(a, run) == default_output(b, run)
    assert snapshot_key(a, 10, 0) == snapshot_key(b, 10, 0)
    assert run_id(a, run) != run_id(a.replace(T=0.2), run)
