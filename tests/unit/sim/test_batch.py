"""BatchSimulation: every flock of a batch is bitwise the flock stepped alone by Simulation."""

import numba
import numpy as np
import pytest

import flockenv.sim.batch as batchmod
from flockenv.sim import (
    BatchSimulation,
    BatchSimulationUnstableError,
    SimConfig,
    Simulation,
    SimulationUnstableError,
)
from flockenv.sim.neighbors import filter_csr

# Flocks of different sizes (N = 27, 64, 60, 216, 48), boxes, laws, T, dt, starts,
# neighbour methods and metric/topological interactions; random starts at high T
# rearrange neighbours, so Verlet lists are rebuilt on the way.
MIXED = [
    SimConfig(L=3, control="linear", g=1.0, T=0.05),
    SimConfig(L=4, control="marginal", lam=0.5, T=0.2, init="random"),
    SimConfig(box=(5, 3, 4), control="quartic", g=0.5, T=0.3, init="random", dt=0.005),
    SimConfig(L=6, control="none", T=0.1, init="random", J=0.5, skin=0.2),
    SimConfig(L=3, control="marginal", T=0.3, init="random", v0=1.3, v0_spread=0.1),
    SimConfig(L=4, control="linear", g=0.1, T=0.05, neighbours="cells"),
    SimConfig(
        box=(4, 4, 3), interaction="topological", n_c=6, control="marginal", T=0.2, init="random"
    ),
    SimConfig(L=3, interaction="topological", n_c=4, control="linear", T=0.1, neighbours="brute"),
]
SEEDS = [0, 1, 2, 3, 4, 5, 6, 7]


def alone(cfg, seed, steps):
    return Simulation(cfg, seed=seed).step(steps)


def assert_same(batch, b, sim):
    assert np.array_equal(batch.pos(b), sim.pos), f"flock {b}: positions differ"
    assert np.array_equal(batch.vel(b), sim.vel), f"flock {b}: velocities differ"
    assert batch.step_counts[b] == sim.step_count


@pytest.fixture
def threads():
    old = numba.get_num_threads()
    yield
    numba.set_num_threads(old)


@pytest.mark.parametrize("split", ["step(k)", "step(1)xk"])
def test_mixed_batch_equals_each_flock_alone(split):
    steps = 150
    batch = BatchSimulation(MIXED, SEEDS)
    if split == "step(k)":
        batch.step(steps)
    else:
        for _ in range(steps):
            batch.step(1)
    for b, (cfg, seed) in enumerate(zip(MIXED, SEEDS, strict=True)):
        assert_same(batch, b, alone(cfg, seed, steps))
    assert all(batch.n_rebuilds(b) >= 1 for b in range(len(MIXED)))
    assert batch.n_rebuilds(1) > 2  # the random hot flock did rebuild its list
    np.testing.assert_allclose(batch.t, [150 * c.dt for c in MIXED])


def test_metric_brute_config_equals_its_simulation():
    # neighbours="brute" runs the engine's all-pairs twin in Simulation; the batch keeps
    # a Verlet list, which is bitwise the same as long as the engine's twins agree.
    cfg = SimConfig(L=4, control="marginal", T=0.2, init="random", neighbours="brute")
    batch = BatchSimulation([cfg, cfg.replace(neighbours="verlet")], [6, 6]).step(150)
    assert_same(batch, 1, alone(cfg.replace(neighbours="verlet"), 6, 150))
    assert_same(batch, 0, alone(cfg, 6, 150))


@pytest.mark.parametrize("n_threads", [1, 2])
def test_thread_count_and_kernel_choice_do_not_matter(n_threads, threads):
    numba.set_num_threads(min(n_threads, numba.config.NUMBA_NUM_THREADS))
    ref = BatchSimulation(MIXED, SEEDS)
    ref._serial = True
    ref.step(60)
    par = BatchSimulation(MIXED, SEEDS)
    par._serial = False
    par.step(25).step(35)
    for b in range(len(MIXED)):
        assert np.array_equal(ref.vel(b), par.vel(b)) and np.array_equal(ref.pos(b), par.pos(b))
    assert_same(par, 0, alone(MIXED[0], SEEDS[0], 60))


def test_many_small_flocks_of_one_size():
    # The collector's case: 64 flocks of N = 27 (B * N above the serial threshold).
    cfgs = [SimConfig(L=3, control="marginal", T=0.1)] * 64
    batch = BatchSimulation(cfgs, range(64))
    assert not batch._serial
    batch.step(40)
    for b in (0, 17, 63):
        assert_same(batch, b, alone(cfgs[b], b, 40))


def test_external_forces_per_flock_and_flat():
    cfgs = [
        SimConfig(L=3, control="external", T=0.1, init="random"),
        SimConfig(L=4, control="external", T=0.05, dt=0.02),
    ]
    batch = BatchSimulation(cfgs, [7, 8])
    sims = [Simulation(c, seed=s) for c, s in zip(cfgs, [7, 8], strict=True)]
    rng = np.random.default_rng(0)
    for k in range(30):
        if k % 2:
            flat = rng.normal(0, 0.5, sum(batch.sizes))
            batch.set_speed_forces(flat)
            for b, s in enumerate(sims):
                s.set_speed_force(flat[batch.offsets[b] : batch.offsets[b + 1]])
        else:
            for b, s in enumerate(sims):
                f = rng.normal(0, 0.5, s.N) if b == 0 else 0.3  # array or scalar
                batch.set_speed_force(b, f)
                s.set_speed_force(f)
        batch.step(2)
        for s in sims:
            s.step(2)
    for b, s in enumerate(sims):
        assert_same(batch, b, s)
        assert np.array_equal(batch.get_state(b).speed_force, s.get_state().speed_force)


def test_per_flock_step_counts_and_states_at_different_steps():
    cfgs = MIXED[:3]
    sims = [alone(c, s, k) for c, s, k in zip(cfgs, SEEDS[:3], [0, 13, 40], strict=True)]
    batch = BatchSimulation.from_simulations(sims)
    assert batch.step_counts.tolist() == [0, 13, 40]
    batch.step(np.array([5, 0, 17]))
    assert batch.step_counts.tolist() == [5, 13, 57]
    for b, (s, k) in enumerate(zip(sims, [5, 0, 17], strict=True)):
        assert_same(batch, b, s.step(k))


def test_set_state_and_get_state_round_trip():
    batch = BatchSimulation(MIXED[:3], SEEDS[:3]).step(20)
    other = alone(MIXED[1], 99, 33)
    batch.set_state(1, other.get_state())  # e.g. an episode reset of flock 1 only
    batch.step(30)
    assert_same(batch, 1, other.step(30))
    assert_same(batch, 0, alone(MIXED[0], SEEDS[0], 50))
    resumed = Simulation(MIXED[2], state=batch.get_state(2)).step(10)
    assert_same(batch.step(10), 2, resumed)
    assert_same(batch, 2, batch.simulation(2))


def test_list_segments_grow_when_full(monkeypatch):
    # A capacity of one entry per bird overflows at the first build: the segments grow
    # and the trajectories are unchanged.
    monkeypatch.setattr(batchmod, "_CAP_PER_BIRD", 1)
    batch = BatchSimulation(MIXED, SEEDS)
    cap0 = int(batch._seg[-1])
    batch.step(80)
    assert int(batch._seg[-1]) > cap0
    for b in (0, 1, 3):
        assert_same(batch, b, alone(MIXED[b], SEEDS[b], 80))


def test_neighbours_cover_the_interacting_pairs():
    batch = BatchSimulation(MIXED[:4], SEEDS[:4]).step(37)
    for b in range(4):
        nl = batch.neighbours(b)
        assert nl.kind == "verlet" and nl.n == batch.sizes[b] and not nl.writeable
        sim = alone(MIXED[b], SEEDS[b], 37)
        got = filter_csr(np.asarray(batch.pos(b)), nl.box, nl.offsets, nl.indices, nl.r_cut)
        want = sim.adjacency()
        assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])


def test_topological_tables_are_the_simulations():
    batch = BatchSimulation(MIXED[6:], SEEDS[6:]).step(23)
    for b, cfg in enumerate(MIXED[6:]):
        nl, sim = batch.neighbours(b), alone(cfg, SEEDS[6 + b], 23)
        assert nl.kind == "topological" and nl.n_c == cfg.n_c and nl.step == 23
        want = sim.neighbours
        assert np.array_equal(nl.offsets, want.offsets)
        assert np.array_equal(nl.indices, want.indices)
        assert np.all(batch.flock(b).neighbour_counts == cfg.n_c)


def test_views_are_read_only():
    batch = BatchSimulation(MIXED[:2], SEEDS[:2])
    for v in (batch.pos(0), batch.vel(1), batch.v0(0), batch.positions, batch.step_counts):
        with pytest.raises(ValueError):
            v.flat[0] = 1.0


def test_unstable_flock_stops_others_finish():
    cfgs = [SimConfig(L=3, control="external", T=0.0), SimConfig(L=3, control="linear", T=0.1)]
    batch = BatchSimulation(cfgs, [0, 1])
    batch.set_speed_force(0, 1e4)  # absurd force: flock 0 runs away within a step
    with pytest.raises(BatchSimulationUnstableError, match="flock 0: step 1.*dt") as exc:
        batch.step(5)
    assert exc.value.flocks == (0,)
    assert isinstance(exc.value, SimulationUnstableError)
    ref = Simulation(cfgs[0], seed=0)
    ref.set_speed_force(1e4)
    with pytest.raises(SimulationUnstableError):
        ref.step(5)
    assert_same(batch, 0, ref)  # left at the last good step, like Simulation
    assert_same(batch, 1, alone(cfgs[1], 1, 5))  # the other flock completed the call


def test_unbatchable_or_bad_input_names_flock_and_field():
    with pytest.raises(ValueError, match="seeds: expected one entry per flock"):
        BatchSimulation(MIXED[:2], [0])
    with pytest.raises(TypeError, match=r"configs\[0\]"):
        BatchSimulation([{"L": 3}])
    state = alone(MIXED[0], 0, 0).get_state()
    with pytest.raises(ValueError, match=r"flock 1: state\.pos: expected shape \(64, 3\)"):
        BatchSimulation(MIXED[:2], states=[None, state])
    batch = BatchSimulation(
        [SimConfig(L=3, control="external"), SimConfig(L=3, control="linear")], [0, 1]
    )
    with pytest.raises(ValueError, match=r"flock 1: set_speed_force: configs\[1\]\.control"):
        batch.set_speed_force(1, 0.0)
    with pytest.raises(ValueError, match=r"flock 1: set_speed_forces: .*control='external'"):
        batch.set_speed_forces(np.zeros(54))
    with pytest.raises(ValueError, match=r"flock 0: speed force: expected shape \(27,\)"):
        batch.set_speed_force(0, np.zeros(5))
    bad = np.zeros(27)
    bad[4] = np.inf
    with pytest.raises(ValueError, match="flock 0: speed force: non-finite value for bird 4"):
        batch.set_speed_force(0, bad)
    ext = BatchSimulation([SimConfig(L=3, control="external")] * 2, [0, 1])
    flat = np.zeros(54)
    flat[30] = np.nan
    with pytest.raises(ValueError, match="flock 1: speed force: non-finite value for bird 3"):
        ext.set_speed_forces(flat)
    with pytest.raises(ValueError, match="n: "):
        batch.step(-1)
    with pytest.raises(ValueError, match="one step count per flock"):
        batch.step([1, 2, 3])
    with pytest.raises(IndexError, match="flock 2"):
        batch.pos(2)


def test_flock_view_steps_its_flock_only_and_reads_like_a_simulation():
    batch = BatchSimulation(MIXED[:3], SEEDS[:3]).step(4)
    view = batch.flock(1)
    assert view.N == 64 and view.config is MIXED[1]
    before = batch.get_state(0)
    view.step(6)
    assert view.step_count == 10 and batch.step_counts.tolist() == [4, 10, 4]
    assert np.array_equal(batch.vel(0), before.vel)
    sim = alone(MIXED[1], SEEDS[1], 10)
    assert np.array_equal(view.pos, sim.pos) and np.array_equal(view.vel, sim.vel)
    assert view.t == pytest.approx(sim.t)
    assert np.array_equal(view.neighbours.offsets, batch.neighbours(1).offsets)
    for got, want in zip(view.adjacency(), sim.adjacency(), strict=True):
        assert np.array_equal(got, want)
    assert np.array_equal(view.neighbour_counts, sim.neighbour_counts)


def test_unstable_message_is_the_simulations():
    cfg = SimConfig(L=3, control="external", T=0.0)
    sim = Simulation(cfg, seed=0)
    sim.set_speed_force(1e4)
    with pytest.raises(SimulationUnstableError) as alone_exc:
        sim.step(3)
    batch = BatchSimulation([cfg, cfg], [0, 0])
    batch.set_speed_force(1, 1e4)
    with pytest.raises(BatchSimulationUnstableError) as exc:
        batch.step(3)
    assert exc.value.messages == {1: str(alone_exc.value)}
    with pytest.raises(SimulationUnstableError, match="^step 1: ") as view_exc:
        batch.flock(1).step(3)
    assert str(view_exc.value) == str(alone_exc.value)


def test_parameter_columns_are_the_kernel_params_fields():
    # The batch kernels rebuild the engine's parameter tuple column by column.
    from flockenv.sim import KernelParams
    from flockenv.sim.batch_kernels import PARAM_FIELDS

    assert PARAM_FIELDS == KernelParams._fields


def test_refresh_neighbours_builds_what_neighbours_builds():
    # One call for many flocks gives each flock the list (and build count) that its
    # own neighbours(b) gives, and the trajectories continue unchanged.
    one, many = BatchSimulation(MIXED, SEEDS), BatchSimulation(MIXED, SEEDS)
    for _ in range(12):
        one.step(3)
        many.step(3)
        for b in range(one.n_flocks):
            one.neighbours(b)
        many.refresh_neighbours()
        for b in range(one.n_flocks):
            a, c = one.neighbours(b), many.neighbours(b)
            assert np.array_equal(a.offsets, c.offsets) and np.array_equal(a.indices, c.indices)
            assert one.n_rebuilds(b) == many.n_rebuilds(b)
    sub = np.array([1, 6], dtype=np.int64)
    many.step(1)
    many.refresh_neighbours(sub)
    assert many._drift2[sub].max() <= many._params[sub, batchmod.HALF_SKIN2].min()
    one.step(1)
    for b in range(one.n_flocks):
        assert np.array_equal(one.vel(b), many.vel(b))


def test_refresh_neighbours_grows_a_full_segment(monkeypatch):
    monkeypatch.setattr(batchmod, "_CAP_PER_BIRD", 1)  # every metric list overflows
    cfgs = [MIXED[0], MIXED[1]]
    batch = BatchSimulation(cfgs, [0, 1])
    batch.refresh_neighbours()
    for b, c in enumerate(cfgs):
        ref = Simulation(c, seed=b).neighbours
        nl = batch.neighbours(b)
        ad = filter_csr(batch.pos(b), c.box_array, nl.offsets, nl.indices, c.r_c)
        ad_ref = filter_csr(batch.pos(b), c.box_array, ref.offsets, ref.indices, c.r_c)
        assert np.array_equal(ad[0], ad_ref[0]) and np.array_equal(ad[1], ad_ref[1])


def test_sums_handed_to_the_batch_give_the_same_step_and_are_read():
    # What the env's observation pass does: leave the neighbour sums of each flock's
    # current state in the batch (its feature kernel, on the flock's list) and mark
    # them valid for its step counter. The next step takes them instead of its own
    # pass: the trajectory is still the flock's alone.
    from flockenv.env.features import local_features_csr_serial

    cfgs = [c for c in MIXED if c.interaction == "metric"]
    batch = BatchSimulation(cfgs, SEEDS[: len(cfgs)])
    sims = [Simulation(c, seed=s) for c, s in zip(cfgs, SEEDS, strict=False)]
    for _ in range(12):
        for b, c in enumerate(cfgs):
            sl = slice(int(batch.offsets[b]), int(batch.offsets[b + 1]))
            nl = batch.neighbours(b)
            vel = np.array(batch.vel(b))
            local_features_csr_serial(
                np.array(batch.pos(b)), vel, np.linalg.norm(vel, axis=1), np.ones(len(vel)),
                c.box_array, c.kernel_params.r_cut2, nl.offsets, nl.indices, 64.0,
                np.empty((len(vel), 4)), batch._nsum[sl],
            )  # fmt: skip
        batch._nsum_step[:] = batch.step_counts
        batch.step(2)  # the first step from the sums, the second on its own
        for s in sims:
            s.step(2)
    for b, s in enumerate(sims):
        assert_same(batch, b, s)
    # Sums marked valid are used: wrong ones change the flock, and only it.
    batch._nsum[:] = 0.0
    batch._nsum_step[0] = batch.step_counts[0]
    batch.step(1)
    for s in sims:
        s.step(1)
    assert not np.array_equal(batch.vel(0), sims[0].vel)
    for b in range(1, len(sims)):
        assert_same(batch, b, sims[b])
    # A new state invalidates them.
    batch._nsum_step[0] = batch.step_counts[0]
    batch.set_state(0, sims[0].get_state())
    assert batch._nsum_step[0] == -1
    batch.step(1)
    assert_same(batch, 0, sims[0].step(1))
