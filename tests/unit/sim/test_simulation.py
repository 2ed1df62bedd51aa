import numba
import numpy as np
import pytest

import flockenv.sim.simulation as simmod
from flockenv.sim import ConfigError, SimConfig, Simulation, SimulationUnstableError
from flockenv.sim.integrate import speed_factor

LAWS = ["linear", "marginal", "quartic", "none"]


def run(cfg, seed=3, steps=300, serial_max=None, chunks=1):
    old = simmod.SERIAL_MAX_N
    if serial_max is not None:
        simmod.SERIAL_MAX_N = serial_max
    try:
        sim = Simulation(cfg, seed=seed)
        for _ in range(chunks):
            sim.step(steps // chunks)
    finally:
        simmod.SERIAL_MAX_N = old
    return sim


@pytest.mark.parametrize("law", LAWS)
def test_fast_paths_equal_brute_twin_metric(law):
    # T large enough to rearrange neighbours (several Verlet rebuilds), random start.
    cfg = SimConfig(L=5, control=law, g=0.5, lam=0.5, T=0.2, init="random")
    ref = run(cfg.replace(neighbours="brute"))
    for variant in (
        run(cfg, serial_max=10**9),  # single-threaded multi-step driver
        run(cfg, serial_max=0),  # parallel kernel
        run(cfg.replace(neighbours="cells"), serial_max=0),
    ):
        assert np.array_equal(variant.pos, ref.pos)
        assert np.array_equal(variant.vel, ref.vel)


def test_rebuilds_happen_and_do_not_change_the_trajectory():
    cfg = SimConfig(L=6, control="linear", g=0.5, T=0.3, init="random", skin=0.1)
    a = run(cfg, serial_max=0)
    assert a.n_rebuilds > 5
    b = run(cfg.replace(skin=1.0), serial_max=0)
    assert np.array_equal(a.vel, b.vel)


@pytest.mark.parametrize("box", [(4, 4, 4), (8, 3, 4)], ids=["cube", "elongated"])
def test_topological_fast_equals_brute(box):
    cfg = SimConfig(
        box=box, interaction="topological", n_c=6, control="marginal", T=0.2, init="random"
    )
    a = run(cfg, steps=100)
    b = run(cfg.replace(neighbours="brute"), steps=100)
    assert np.array_equal(a.vel, b.vel) and np.array_equal(a.pos, b.pos)
    assert np.all(a.neighbour_counts == 6)


def test_thread_count_and_step_splitting_do_not_matter():
    cfg = SimConfig(L=12, control="marginal", T=0.1)  # N = 1728: parallel path
    assert cfg.N > simmod.SERIAL_MAX_N
    old = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = run(cfg, steps=120)
    finally:
        numba.set_num_threads(old)
    two = run(cfg, steps=120, chunks=4)
    assert np.array_equal(one.vel, two.vel) and np.array_equal(one.pos, two.pos)


def test_same_seed_same_trajectory_other_seed_differs():
    cfg = SimConfig(L=4, control="linear", g=0.1, T=0.05)
    a, b, c = run(cfg, seed=1), run(cfg, seed=1), run(cfg, seed=2)
    assert np.array_equal(a.vel, b.vel)
    assert not np.array_equal(a.vel, c.vel)


def test_resume_from_state_is_identical():
    cfg = SimConfig(L=5, control="marginal", T=0.1)
    full = run(cfg, steps=400)
    half = run(cfg, steps=200)
    resumed = Simulation(cfg, state=half.get_state()).step(200)
    assert resumed.step_count == 400
    assert np.array_equal(resumed.vel, full.vel) and np.array_equal(resumed.pos, full.pos)


def test_external_law_reproduces_builtin_linear_exactly():
    g, cfg = 0.3, SimConfig(L=4, control="linear", g=0.3, T=0.05, init="random")
    builtin = run(cfg, steps=50)
    ext = Simulation(cfg.replace(control="external"), seed=3)
    for _ in range(50):
        v = np.asarray(ext.vel)
        speed = np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1] + v[:, 2] * v[:, 2])
        ext.set_speed_force(2 * g * (ext.v0 - speed))
        ext.step(1)
    np.testing.assert_allclose(ext.vel, builtin.vel, rtol=0, atol=1e-13)


@pytest.mark.parametrize("law", ["linear", "marginal", "quartic", "none", "external"])
def test_speed_factor_matches_paper_forces(law, rng):
    code = {"none": 0, "linear": 1, "marginal": 2, "quartic": 3, "external": 4}[law]
    g, lam, v0, f = 0.7, 1.3, 1.1, -0.4
    for _ in range(20):
        v = rng.normal(size=3)
        s = np.linalg.norm(v)
        expected = {
            "linear": 2 * g * v / s * (v0 - s),
            "marginal": 8 * lam / v0**6 * v * (v0**2 - v @ v) ** 3,
            "quartic": g / v0**2 * v * (v0**2 - v @ v),
            "none": 0 * v,
            "external": f * v / s,
        }[law]
        np.testing.assert_allclose(
            speed_factor(code, s, v0, g, lam, f) * v, expected, rtol=1e-12, atol=1e-15
        )


def test_quartic_equals_linear_to_leading_order():
    # V_quartic = g/(4 v0^2)(v.v - v0^2)^2 ~ g (v - v0)^2: the radial forces differ by
    # -(g/v0^2) s (s^2 - v0^2) + 2 g (s - v0) = -g dv^2 (3 v0 + dv) / v0^2 exactly, s = v0 + dv.
    g, v0 = 0.5, 1.3
    for dv in (1e-1, 1e-2, -1e-3):
        s = v0 + dv
        lin, quart = speed_factor(1, s, v0, g, 0, 0) * s, speed_factor(3, s, v0, g, 0, 0) * s
        assert quart - lin == pytest.approx(-g * dv**2 * (3 * v0 + dv) / v0**2, rel=1e-9)


def test_heterogeneous_v0():
    cfg = SimConfig(L=4, control="linear", g=1.0, T=0.0, J=0.0)
    v0 = np.linspace(0.8, 1.2, 64)
    sim = Simulation(cfg, seed=0, v0=v0)
    sim.step(2000)  # J = 0, T = 0: each bird relaxes to its own v0
    np.testing.assert_allclose(np.linalg.norm(sim.vel, axis=1), v0, rtol=1e-9)
    spread = Simulation(cfg.replace(v0_spread=0.1), seed=0)
    assert 0.05 < np.std(spread.v0) < 0.15
    with pytest.raises(ConfigError, match="v0"):
        Simulation(cfg, seed=0, v0=np.ones(3))


def test_stability_guard_names_dt():
    cfg = SimConfig(L=4, control="external", T=0.0)
    sim = Simulation(cfg, seed=0)
    sim.set_speed_force(1e4)  # absurd force: speeds run away within a step
    with pytest.raises(SimulationUnstableError, match="dt"):
        sim.step(5)
    assert np.all(np.isfinite(sim.vel))  # state left at the last good step


def test_set_speed_force_validation():
    sim = Simulation(SimConfig(L=3, control="external"), seed=0)
    with pytest.raises(ValueError, match="shape"):
        sim.set_speed_force(np.zeros(5))
    bad = np.zeros(27)
    bad[4] = np.nan
    with pytest.raises(ValueError, match="bird 4"):
        sim.set_speed_force(bad)
    with pytest.raises(ValueError, match="external"):
        Simulation(SimConfig(L=3), seed=0).set_speed_force(0.0)


def test_state_is_read_only_and_lattice_start():
    sim = Simulation(SimConfig(L=4), seed=0)
    with pytest.raises(ValueError):
        sim.pos[0, 0] = 1.0
    assert np.all(sim.neighbour_counts == 6)  # the paper's lattice start: n_c = 6 at t = 0
    np.testing.assert_allclose(sim.vel, np.tile([1.0, 0, 0], (64, 1)))
