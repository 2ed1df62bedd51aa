"""Observables take the simulation's neighbour list (``neighbours=``) and equal a fresh build."""

import numpy as np
import pytest

import flockenv.sim.neighbour_list as nlmod
from flockenv.observables import adjacency, energy, neighbour_counts
from flockenv.sim import SimConfig, Simulation


@pytest.mark.parametrize("neighbours", ["verlet", "cells", "brute"])
def test_metric_network_from_the_list_equals_a_bare_snapshot(neighbours, monkeypatch):
    cfg = SimConfig(L=7, control="marginal", T=0.3, init="random", neighbours=neighbours)
    sim = Simulation(cfg, seed=5).step(30)
    pos, vel, nl = np.array(sim.pos), np.array(sim.vel), sim.neighbours
    bare = adjacency(pos, sim.box, cfg.r_c)
    counts = neighbour_counts(pos, sim.box, cfg.r_c)
    h = energy(pos, vel, sim.box, r_c=cfg.r_c)

    def no_build(*args, **kwargs):
        raise AssertionError("built a list although one was given")

    monkeypatch.setattr(nlmod, "allocate", no_build)
    monkeypatch.setattr("flockenv.observables.order.allocate", no_build)
    got = adjacency(pos, sim.box, neighbours=nl)  # r_c: the list's
    assert np.array_equal(got[0], bare[0]) and np.array_equal(got[1], bare[1])
    assert np.array_equal(neighbour_counts(pos, sim.box, neighbours=nl), counts)
    assert energy(pos, vel, sim.box, r_c=cfg.r_c, neighbours=nl) == h
    # A smaller radius is a filter of the same list.
    small = adjacency(pos, sim.box, 1.0, neighbours=nl)
    monkeypatch.undo()
    fresh = adjacency(pos, sim.box, 1.0)
    assert np.array_equal(small[0], fresh[0]) and np.array_equal(small[1], fresh[1])


def test_topological_network_from_the_list_is_the_steps_table():
    cfg = SimConfig(L=5, interaction="topological", n_c=7, T=0.2, init="random")
    sim = Simulation(cfg, seed=2).step(10)
    pos, vel, nl = np.array(sim.pos), np.array(sim.vel), sim.neighbours
    off, nb = adjacency(pos, sim.box, n_c=7, neighbours=nl)
    assert np.shares_memory(nb, nl.indices)
    fresh = adjacency(pos, sim.box, n_c=7)
    assert np.array_equal(off, fresh[0]) and np.array_equal(nb, fresh[1])
    assert energy(pos, vel, sim.box, neighbours=nl) == energy(pos, vel, sim.box, n_c=7)


def test_a_list_that_does_not_match_raises():
    sim = Simulation(SimConfig(L=6), seed=0)
    pos, nl = np.array(sim.pos), sim.neighbours
    with pytest.raises(ValueError, match="metric"):
        adjacency(pos, sim.box, n_c=6, neighbours=nl)
    with pytest.raises(ValueError, match="radius the list covers"):
        adjacency(pos, sim.box, 2.0, neighbours=nl)
    with pytest.raises(ValueError, match="birds"):
        adjacency(pos[:100], sim.box, neighbours=nl)
    topo = Simulation(SimConfig(L=6, interaction="topological"), seed=0).neighbours
    with pytest.raises(ValueError, match="n_c"):
        adjacency(pos, sim.box, n_c=5, neighbours=topo)
