"""The engine's yardstick (benchmarks/reference_verlet.py) is correct: list and step."""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from flockenv.sim import SimConfig, Simulation

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location(
    "reference_verlet", ROOT / "benchmarks" / "reference_verlet.py"
)
ref = importlib.util.module_from_spec(_spec)
sys.modules["reference_verlet"] = ref
_spec.loader.exec_module(ref)


@pytest.mark.parametrize("box", [(5.0, 4.0, 3.0), (8.0, 2.5, 2.0)])
def test_the_verlet_list_is_every_pair_within_its_radius(box):
    # Boxes two and one cell wide too: a neighbour cell must not be listed twice.
    rng = np.random.default_rng(0)
    b = np.array(box)
    pos = rng.uniform(0, 1, (80, 3)) * b
    start, nbr = ref.build_list(pos, b, 1.2)
    for i in range(len(pos)):
        d = pos - pos[i]
        d -= b * np.rint(d / b)
        want = set(np.flatnonzero((d**2).sum(1) < 1.44)) - {i}
        got = nbr[start[i] : start[i + 1]].tolist()
        assert len(got) == len(set(got)) and set(got) == want


def test_without_noise_the_reference_follows_the_engine():
    # T = 0 (no noise draw in either): 30 steps of both from the engine's state after 200
    # steps agree to rounding (the sums run in another order), rebuilds included.
    cfg = SimConfig(L=5, control="marginal", lam=1.0, v0=1.0, T=0.0, dt=0.01)
    sim = Simulation(SimConfig(L=5, control="marginal", lam=1.0, v0=1.0, T=0.05), seed=3)
    sim.step(200)
    eng = Simulation(cfg, state=sim.get_state())
    flock = ref.ReferenceFlock(
        sim.pos, sim.vel, (5.0, 5.0, 5.0), J=cfg.J, r_c=cfg.r_c, v0=1.0, lam=1.0, T=0.0, dt=0.01
    )
    eng.step(30)
    flock.run(30)
    np.testing.assert_allclose(flock.vel, eng.vel, rtol=0, atol=1e-12)
    d = flock.pos - eng.pos
    d -= 5.0 * np.rint(d / 5.0)
    assert np.abs(d).max() < 1e-12
    assert flock.rebuilds >= 2  # the first build and at least one on the way (0.3 > skin / 2)
