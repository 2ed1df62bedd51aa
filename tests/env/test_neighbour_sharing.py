"""The env's local features read the simulation's neighbour list instead of building one."""

import numpy as np
import pytest

import flockenv.sim.neighbour_list as nlmod
from flockenv.env import parallel_env
from flockenv.env.features import (
    NO_SUMS,
    NeighbourFeatures,
    local_features_brute,
    local_features_csr,
    local_features_csr_serial,
)
from flockenv.sim import SimConfig, Simulation

FEATURES = ["nbr_speed", "speed_diff", "alignment", "nbr_count"]


def _state(sim):
    pos, vel = np.array(sim.pos), np.array(sim.vel)
    return pos, vel, np.linalg.norm(vel, axis=1), np.array(sim.v0)


@pytest.mark.parametrize(
    "kw",
    [
        dict(L=3),
        dict(L=8),
        dict(L=8, neighbours="cells"),
        dict(L=5, neighbours="brute"),
        dict(box=(9, 8, 7), skin=0.2),
    ],
    ids=["N27", "N512", "cells", "brute", "elongated"],
)
def test_features_from_the_simulations_list_equal_a_bare_snapshot(kw):
    cfg = SimConfig(control="linear", g=0.5, T=0.3, init="random", **kw)
    sim = Simulation(cfg, seed=3).step(40)  # drift: the Verlet list is not fresh
    pos, vel, speed, v0 = _state(sim)
    shared = NeighbourFeatures(sim.box, cfg.r_c, cfg.skin, cfg.N)
    bare = NeighbourFeatures(sim.box, cfg.r_c, cfg.skin, cfg.N)
    got = shared.compute(pos, vel, speed, v0, sim.neighbours).copy()
    np.testing.assert_array_equal(got, bare.compute(pos, vel, speed, v0))
    assert shared.n_rebuilds == 0  # it built nothing of its own


def test_topological_features_from_the_step_table_equal_a_fresh_table():
    cfg = SimConfig(L=5, interaction="topological", n_c=6, T=0.3, init="random")
    sim = Simulation(cfg, seed=1).step(15)
    pos, vel, speed, v0 = _state(sim)
    feats = NeighbourFeatures(sim.box, cfg.r_c, cfg.skin, cfg.N)
    got = feats.compute(pos, vel, speed, v0, sim.neighbours).copy()
    fresh = nlmod.allocate(pos, sim.box, kind="topological", n_c=6)
    np.testing.assert_array_equal(got, feats.compute(pos, vel, speed, v0, fresh))
    np.testing.assert_allclose(got[:, 3], 6 / 64)


def test_features_reject_a_list_that_does_not_fit():
    sim = Simulation(SimConfig(L=5, r_c=1.2), seed=0)
    pos, vel, speed, v0 = _state(sim)
    with pytest.raises(ValueError, match="r_c"):
        NeighbourFeatures(sim.box, 1.8, 0.4, 125).compute(pos, vel, speed, v0, sim.neighbours)
    with pytest.raises(ValueError, match="birds"):
        NeighbourFeatures(sim.box, 1.2, 0.4, 64).compute(pos, vel, speed, v0, sim.neighbours)


@pytest.mark.parametrize("substeps", [1, 3])
def test_topological_observations_reuse_the_steps_table(monkeypatch, substeps):
    env = parallel_env(
        L=4, interaction="topological", n_c=6, init="random", T=0.1, substeps=substeps,
        features=FEATURES,
    )  # fmt: skip
    env.reset_array(seed=0)
    calls = []
    for name in ("topological_neighbours_cells", "topological_neighbours_cells_serial"):
        real = getattr(nlmod, name)

        def counted(*args, _real=real):
            calls.append(1)
            return _real(*args)

        monkeypatch.setattr(nlmod, name, counted)
    builds = env.sim.n_rebuilds
    for _ in range(8):
        env.step_array(np.zeros(env.n_birds))
    # One n_c table per physics step: the one built to observe is the next step's.
    assert len(calls) == 8 * substeps == env.sim.n_rebuilds - builds


def test_metric_observations_build_no_list(monkeypatch):
    env = parallel_env(L=8, init="random", T=0.2, skin=0.2, features=FEATURES)
    env.reset_array(seed=0)
    calls = []
    real = nlmod.CellGeometry.verlet

    def counted(self, *args, **kwargs):
        calls.append(1)
        return real(self, *args, **kwargs)

    monkeypatch.setattr(nlmod.CellGeometry, "verlet", counted)
    builds = env.sim.n_rebuilds
    for _ in range(40):
        env.step_array(np.zeros(env.n_birds))
    # Every build is a rebuild of the simulation's own rule (there are some: T, skin).
    assert len(calls) == env.sim.n_rebuilds - builds > 0
    assert env._features.n_rebuilds == 0


def test_local_features_parallel_and_serial_compilations_agree(rng):
    box = np.full(3, 7.0)
    pos = rng.random((343, 3)) * box
    vel = rng.normal(size=(343, 3))
    speed = np.linalg.norm(vel, axis=1)
    nl = nlmod.allocate(pos, box, kind="verlet", r_c=1.2, skin=0.4)
    outs = []
    for kernel in (local_features_csr, local_features_csr_serial):
        out = np.empty((343, 4))
        kernel(pos, vel, speed, np.ones(343), box, 1.44, nl.offsets, nl.indices, 64.0, out, NO_SUMS)
        outs.append(out)
    np.testing.assert_array_equal(*outs)
    # Sums in increasing j order: the all-pairs twin's bits, whatever the list.
    brute = np.empty((343, 4))
    local_features_brute(pos, vel, speed, np.ones(343), box, 1.44, 64.0, brute)
    np.testing.assert_array_equal(outs[0], brute)
