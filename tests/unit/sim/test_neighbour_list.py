"""The run's neighbour list: one owner (Simulation), read-only loans, no duplicate builds."""

import dataclasses
import inspect
import math

import numpy as np
import pytest

import flockenv.sim.integrate as integrate
import flockenv.sim.neighbour_list as nlmod
from flockenv.observables.order import adjacency as bare_adjacency
from flockenv.sim import KernelParams, NeighbourList, SimConfig, Simulation
from flockenv.sim.cells import cell_grid, neighbour_cell_table
from flockenv.sim.config import CONTROL_CODE
from flockenv.sim.neighbors import (
    topological_neighbours_cells,
    topological_neighbours_cells_serial,
    verlet_list_cells,
    verlet_list_cells_serial,
)
from flockenv.sim.state import initial_state


def test_simulation_lends_a_read_only_list():
    sim = Simulation(SimConfig(L=6, control="marginal", T=0.1), seed=0).step(3)
    nl = sim.neighbours
    assert isinstance(nl, NeighbourList) and nl.kind == "verlet" and not nl.writeable
    for name in ("offsets", "indices", "ref_pos", "ref_vbar"):
        arr = getattr(nl, name)
        assert not arr.flags.writeable
        with pytest.raises(ValueError):
            arr[0] = 0
    with pytest.raises(dataclasses.FrozenInstanceError):
        nl.offsets = np.zeros(3)
    a, b = sim.adjacency()
    with pytest.raises(ValueError):
        b[0] = 0
    # Fetching it again between steps gives the same object; the step keeps it.
    assert sim.neighbours is nl


@pytest.mark.parametrize(
    "kw",
    [
        dict(neighbours="verlet"),
        dict(neighbours="cells"),
        dict(neighbours="brute"),
        dict(interaction="topological", n_c=6),
        dict(interaction="topological", n_c=6, neighbours="brute"),
    ],
    ids=["verlet", "cells", "brute", "topological", "topological_brute"],
)
def test_adjacency_reads_the_current_list_without_rebuilding(kw, monkeypatch):
    cfg = SimConfig(L=6, control="marginal", T=0.05, **kw)
    sim = Simulation(cfg, seed=1).step(7)
    first = sim.adjacency()
    builds = sim.n_rebuilds
    nl = sim.neighbours

    def no_build(*args, **kwargs):
        raise AssertionError("adjacency() rebuilt the neighbour list")

    monkeypatch.setattr(nlmod, "_rebuild", no_build)
    assert sim.adjacency() is first  # once per step, then cached
    assert sim.neighbours is nl and sim.n_rebuilds == builds == nl.n_builds
    if cfg.interaction == "topological":
        assert np.shares_memory(first[1], nl.indices)  # the step's own table
    monkeypatch.undo()
    n_c = cfg.n_c if cfg.interaction == "topological" else None
    fresh = bare_adjacency(np.array(sim.pos), sim.box, cfg.r_c, n_c)
    assert np.array_equal(first[0], fresh[0]) and np.array_equal(first[1], fresh[1])
    assert np.array_equal(sim.neighbour_counts, np.diff(fresh[0]))


def test_a_list_fetched_between_steps_is_the_one_the_next_step_uses():
    # Topological tables are valid for one step only: observing between steps and
    # stepping must cost one build per step, not two.
    sim = Simulation(SimConfig(L=4, interaction="topological", T=0.1, init="random"), seed=2)
    for k in range(6):
        sim.adjacency()
        assert sim.neighbours.step == sim.step_count
        sim.step(1)
        assert sim.n_rebuilds == k + 1


def test_serial_driver_continues_the_simulations_list():
    # N = 27 runs step batches in the single-threaded driver. A noiseless lattice
    # translates as a whole: the drift-corrected rule never rebuilds, across calls.
    sim = Simulation(SimConfig(L=3, control="marginal", T=0.0), seed=0)
    for _ in range(5):
        sim.step(10)
    assert sim.n_rebuilds == 1
    # A hot flock with a thin skin rebuilds inside the driver; the list it hands back
    # is current for the final positions.
    hot = Simulation(SimConfig(L=3, control="linear", g=0.5, T=0.5, skin=0.1), seed=0)
    hot.step(200)
    assert hot.n_rebuilds > 5 and hot.neighbours.n_builds == hot.n_rebuilds
    fresh = bare_adjacency(np.array(hot.pos), hot.box, hot.config.r_c)
    assert all(np.array_equal(x, y) for x, y in zip(hot.adjacency(), fresh, strict=True))


def test_set_state_drops_the_list():
    cfg = SimConfig(L=5, control="marginal", T=0.1, init="random")
    sim = Simulation(cfg, seed=0).step(5)
    old = sim.neighbours
    other = initial_state(cfg, seed=9)
    other.step = sim.step_count  # same step counter, other positions
    sim.set_state(other)
    assert sim.neighbours is not old
    fresh = bare_adjacency(other.pos, sim.box, cfg.r_c)
    assert np.array_equal(sim.adjacency()[1], fresh[1])


def test_update_rule_of_a_bare_verlet_list(rng):
    box = np.full(3, 8.0)
    pos = rng.random((512, 3)) * box
    nl = nlmod.allocate(pos, box, kind="verlet", r_c=1.2, skin=0.4)
    assert nl.n_builds == 1 and nl.step is None and nl.r_list == pytest.approx(1.6)
    assert nlmod.update(nl, pos) is nl
    # The whole flock translated (and wrapped): no pair changed, no rebuild.
    moved = (pos + np.array([5.3, -2.1, 7.9])) % box
    assert nlmod.update(nl, moved) is nl
    # One bird moved more than skin / 2 relative to the rest: rebuilt.
    kicked = pos.copy()
    kicked[7, 0] = (kicked[7, 0] + 0.25) % box[0]
    new = nlmod.update(nl, kicked)
    assert new is not nl and new.n_builds == 2
    assert np.array_equal(new.ref_pos, kicked)
    # The simulation's measured drift, when given, decides instead.
    assert nlmod.update(nl, kicked, drift2=0.0) is nl
    with pytest.raises(ValueError, match="shape"):
        nlmod.update(nl, pos[:10])


def test_exact_lists_are_valid_for_their_step_only(rng):
    box = np.full(3, 5.0)
    pos = rng.random((125, 3)) * box
    nl = nlmod.allocate(pos, box, kind="topological", n_c=6, step=3)
    assert nl.exact and nl.r_cut == math.inf
    assert nlmod.update(nl, pos, step=3) is nl
    assert nlmod.update(nl, pos, step=4) is not nl
    with pytest.raises(ValueError, match="n_c"):
        nlmod.allocate(pos, box, kind="topological", n_c=125)
    with pytest.raises(ValueError, match="skin"):
        nlmod.allocate(pos, box, kind="verlet", r_c=1.2)


@pytest.mark.parametrize("box", [(6.0, 6.0, 6.0), (9.0, 4.0, 5.0), (3.0, 3.0, 3.0)], ids=str)
def test_builders_parallel_and_serial_compilations_agree(rng, box):
    box = np.array(box)
    pos = rng.random((int(np.prod(box)), 3)) * box
    r = 1.6
    ncell = cell_grid(box, r)
    table, tcount = neighbour_cell_table(ncell)
    par = verlet_list_cells(pos, box, ncell, table, tcount, r)
    ser = verlet_list_cells_serial(pos, box, ncell, table, tcount, r)
    assert np.array_equal(par[0], ser[0]) and np.array_equal(par[1], ser[1])
    topo = cell_grid(box, 1.5)
    assert np.array_equal(
        topological_neighbours_cells(pos, box, 6, topo),
        topological_neighbours_cells_serial(pos, box, 6, topo),
    )


@pytest.mark.parametrize("interaction", ["metric", "topological"])
def test_step_kernel_parallel_and_serial_compilations_agree(interaction):
    cfg = SimConfig(L=6, control="marginal", T=0.2, init="random", interaction=interaction)
    sim = Simulation(cfg, seed=4).step(20)
    nl = sim.neighbours
    pos, vel = np.array(sim.pos), np.array(sim.vel)
    outs = []
    for kernel in (integrate.step_csr, integrate.step_csr_serial):
        pn, vn, counts = np.empty_like(pos), np.empty_like(vel), np.zeros(cfg.N, dtype=np.int64)
        d2, bad = kernel(
            pos, vel, pn, vn, nl.offsets, nl.indices, np.array(sim.v0), np.zeros(cfg.N), counts,
            nl.ref_pos, nl.ref_vbar, nl.step, np.uint64(5), sim.step_count, sim.box,
            cfg.kernel_params,
        )  # fmt: skip
        outs.append((pn, vn, counts, d2, bad))
    for a, b in zip(*outs, strict=True):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("interaction", ["metric", "topological"])
def test_kernel_params_match_the_config(interaction):
    cfg = SimConfig(
        L=6, J=0.7, g=0.3, lam=1.7, T=0.02, dt=0.005, r_c=1.4, skin=0.3, control="quartic",
        v0=1.3, max_speed_factor=15.0, interaction=interaction,
    )  # fmt: skip
    p = cfg.kernel_params
    assert isinstance(p, KernelParams)
    expected = {
        "J": 0.7,
        "law": CONTROL_CODE["quartic"],
        "g": 0.3,
        "lam": 1.7,
        "dt": 0.005,
        "noise_std": math.sqrt(2 * 0.02 * 0.005),
        "r_cut2": 1.4 * 1.4 if interaction == "metric" else math.inf,
        "r_list": 1.4 + 0.3,
        "half_skin2": (0.5 * 0.3) ** 2,
        "limit2": (15.0 * 1.3) ** 2,
    }
    assert p._asdict() == expected
    assert type(p.law) is int and all(
        type(v) is float for k, v in p._asdict().items() if k != "law"
    )
    # The kernels unpack the tuple by position: every unpacking of p is the field order.
    import re

    unpacks = re.findall(r"^\s*([\w, ]+) = p\b", inspect.getsource(integrate), re.M)
    assert len(unpacks) >= 4
    assert all(u.strip() == ", ".join(KernelParams._fields) for u in unpacks), unpacks


def test_simulation_passes_the_config_params():
    cfg = SimConfig(L=4, control="linear", g=0.4, v0_spread=0.1)
    sim = Simulation(cfg, seed=0)
    assert sim._params == cfg.kernel_params._replace(
        limit2=(cfg.max_speed_factor * float(np.max(sim.v0))) ** 2
    )
    assert sim._kp == tuple(sim._params)
