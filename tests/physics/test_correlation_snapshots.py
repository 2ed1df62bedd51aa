"""The fast C(r) estimator against the exact O(N^2) sum on real simulated flocks."""

import numpy as np
import pytest

from flockenv.observables.correlation import SpeedCorrelation, speed_correlation_counts
from flockenv.sim import SimConfig, Simulation

pytestmark = pytest.mark.physics


@pytest.fixture(scope="module", params=[16, 32], ids=["N4096", "N32768"])
def snapshot(request):
    # Ordered marginal flock in the weak-rewiring regime, 30 time units after the lattice start.
    cfg = SimConfig(L=request.param, control="marginal", v0=0.1, T=5e-4)
    sim = Simulation(cfg, seed=11).step(3000)
    return np.array(sim.pos), np.array(sim.vel), sim.box


def test_fast_xi_within_one_percent_of_exact(snapshot):
    pos, vel, box = snapshot
    exact = SpeedCorrelation(dr=0.25, method="exact").compute(pos, vel, box)
    fast = SpeedCorrelation(dr=0.25, method="fast").compute(pos, vel, box)
    xi_e, r0_e, xi_f, r0_f = exact.xi, exact.r0, fast.xi, fast.r0
    assert xi_e > 0.5  # a resolved correlation, not a degenerate case
    assert abs(xi_f / xi_e - 1) < 0.01, (xi_f, xi_e)
    assert abs(r0_f - r0_e) < 0.25  # within one bin


def test_sum_rule_on_real_snapshot(snapshot):
    pos, vel, box = snapshot
    speeds = np.linalg.norm(vel, axis=1)
    dv = speeds - speeds.mean()
    for method in ("exact", "fast"):
        _, num, _ = speed_correlation_counts(pos, vel, box, dr=0.25, method=method)
        assert num.sum() == pytest.approx(-np.sum(dv**2), rel=1e-10)
