"""Lattice-field predictions of ``C(r)``, ``xi`` and ``<dv^2>`` against the engine.

Flocks start on the lattice (paper, Methods: density 1, ``r_c = 1.2``, 6 neighbours,
``dt = 0.01``, ``J = 1``) with ``v0 = 0.1``, so that at ``tau = T / v0^2 = 0.002`` the birds
wander only a few hundredths of a spacing from their sites over a run (weak rewiring):
the fixed-network linear theory applies. ``tau`` alone sets the velocity statistics.

Statistics: the snapshots of a run (one every 2 time units, longer than the slowest radial
relaxation time ``1 / (J lambda_min)``: 1.7 at L = 8, 6.6 at L = 16) are cut into
``B = 10`` consecutive batches of at least 30 time units each; ``xi`` of each batch's mean
``C`` gives the standard error ``SE = std / sqrt(B)``. The theory is eq. (17) on the
EXPECTED ``C``, so the run's ``xi`` is eq. (17) on the snapshot-averaged ``C`` (pair counts
summed), not the mean of per-snapshot ``xi`` (that estimator is biased by a few % at N = 64).
The pair jitter that splits lattice shells across bin edges is measured from the tracked
nearest-neighbour displacements of the run, not fitted.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flockenv.observables.correlation import SpeedCorrelation, correlation_length
from flockenv.sim import SimConfig, Simulation
from flockenv.theory.field import (
    lattice_speed_variance,
    linear_lattice_correlation_length,
    marginal_correlation_length,
    massless_correlation_length,
)

pytestmark = pytest.mark.physics

V0 = 0.1
TAU = 0.002
DT = 0.01
N_BATCH = 10
#: Acceptance in standard errors: with B = 10 batches (9 degrees of freedom) a 3 SE
#: deviation has a two-sided probability of 1.5 %.
K_SE = 3.0
#: Model error allowed to the Hartree closure of marginal control on top of the
#: statistics: the closure drops the fluctuations of <delta^2> and the delta^4 asymmetry
#: of the force; deviations measured while developing it were <= 0.7 % at L = 8.
HARTREE_MODEL_ERROR = 0.02


def _run(L, control, par, *, seed, n_snap, every=200, therm=2000):
    """Run a lattice flock; return xi of the mean C, its batch SE, jitter and <dv^2>/v0^2."""
    kw = {"g": par} if control == "linear" else {"lam": par}
    cfg = SimConfig(L=L, control=control, v0=V0, T=TAU * V0**2, J=1.0, dt=DT, **kw)
    sim = Simulation(cfg, seed=seed)
    n = cfg.N
    sc = SpeedCorrelation(dr=0.25, method="exact", min_pairs=max(1, math.ceil(0.1 * n)))
    idx = np.arange(n).reshape(L, L, L)
    # Nearest-neighbour pairs of the lattice (ordering: last axis fastest).
    pairs = [(idx.ravel(), np.roll(idx, -1, axis=a).ravel()) for a in range(3)]
    pos0 = sim.pos.copy()
    sim.step(therm)
    per_batch = n_snap // N_BATCH
    num_b, cnt_b = [], []
    jit2, var = [], []
    for _ in range(N_BATCH):
        num, cnt = 0.0, 0
        for _snap in range(per_batch):
            sim.step(every)
            sc.compute(sim.pos, sim.vel, sim.box)
            num, cnt = num + sc.numerator, cnt + sc.n_pairs
            s = np.linalg.norm(sim.vel, axis=1)
            var.append(s.var())
            for i, j in pairs:
                d = (sim.pos[j] - sim.pos[i]) - (pos0[j] - pos0[i])
                d -= L * np.rint(d / L)  # minimum image of the change in the pair vector
                jit2.append(np.mean(d * d))
        num_b.append(num)
        cnt_b.append(cnt)
    r, mp = sc.r, sc.min_pairs

    def mean_c(num, cnt):
        # Bins no pair reached are empty (NaN), not 0/0.
        return np.divide(num, cnt, out=np.full(np.shape(num), np.nan), where=cnt > 0)

    # min_pairs applies per snapshot; summed counts are compared with per_batch times it.
    xi_b = [
        correlation_length(r, mean_c(nb, cb), cb / per_batch, mp)[0]
        for nb, cb in zip(num_b, cnt_b, strict=True)
    ]
    num_all, cnt_all = sum(num_b), sum(cnt_b)
    xi = correlation_length(r, mean_c(num_all, cnt_all), cnt_all / (per_batch * N_BATCH), mp)[0]
    return {
        "xi": xi,
        "se": float(np.std(xi_b, ddof=1) / math.sqrt(N_BATCH)),
        "jitter": math.sqrt(float(np.mean(jit2))),
        "var": float(np.mean(var)) / V0**2,
        "var_se": float(np.std(np.mean(np.reshape(var, (N_BATCH, -1)), axis=1), ddof=1))
        / V0**2
        / math.sqrt(N_BATCH),
    }


@pytest.mark.parametrize(("L", "seed"), [(6, 1), (8, 2)])
def test_massless_xi_matches_small_g_linear_flock(L, seed):
    """Claim (a)'s reference: linear g = 1e-3 (bulk mass length sqrt(J/2g) = 22 > L).

    Asserts |xi_sim - xi_theory(g = 1e-3, measured jitter)| <= 3 SE, and that this theory
    is the massless reference to 0.5 % (g = 1e-3 is massless at these sizes). Also asserts
    the variance across birds of eq. (16)'s dv equals the
    lattice sum T/N sum_{k != 0} 1/(a_k (1 - dt a_k/2)) (Euler scheme) within 3 SE plus
    1 % for the O(tau) terms of |v| (perpendicular fluctuations) and rewiring.
    """
    res = _run(L, "linear", 1e-3, seed=seed, n_snap=300)
    xi_th = linear_lattice_correlation_length(1e-3, L, pair_jitter=res["jitter"])
    xi_0 = massless_correlation_length(L, pair_jitter=res["jitter"])
    print(f"L={L}: xi_sim={res['xi']:.4f}+-{res['se']:.4f} xi_th={xi_th:.4f} {res}")
    assert abs(res["xi"] - xi_th) <= K_SE * res["se"]
    assert abs(xi_th / xi_0 - 1.0) < 0.005
    var_th = lattice_speed_variance(L, g=1e-3, T=TAU, uniform_mode=False, dt=DT)
    assert abs(res["var"] - var_th) <= K_SE * res["var_se"] + 0.01 * var_th


def test_marginal_xi_ratio_matches_hartree_closure_at_L8():
    """xi_marginal / xi_ref at L = 8, lam tau = 0.004, 0.04, 0.1 (lam = 2, 20, 50).

    Prediction: lattice xi at the Hartree g_eff (with the box's modes, its uniform mode and
    the Euler scheme) over the massless xi, both at the jitter measured in their runs.
    Tolerance: 3 SE of the ratio (SEs of both runs in quadrature) plus the stated model
    error HARTREE_MODEL_ERROR (2 %) of the closure. Predicted ratios 0.96, 0.84, 0.78.
    """
    L = 8
    ref = _run(L, "linear", 1e-3, seed=3, n_snap=300)
    xi_ref_th = massless_correlation_length(L, pair_jitter=ref["jitter"])
    for lam in (2.0, 20.0, 50.0):
        m = _run(L, "marginal", lam, seed=4, n_snap=300)
        xi_m_th = marginal_correlation_length(lam, TAU, L, pair_jitter=m["jitter"], dt=DT)
        ratio, ratio_th = m["xi"] / ref["xi"], xi_m_th / xi_ref_th
        se = ratio * math.hypot(m["se"] / m["xi"], ref["se"] / ref["xi"])
        print(f"lam={lam}: ratio_sim={ratio:.4f}+-{se:.4f} ratio_th={ratio_th:.4f}")
        assert abs(ratio - ratio_th) <= K_SE * se + HARTREE_MODEL_ERROR * ratio_th


@pytest.mark.slow
def test_marginal_xi_ratio_matches_hartree_closure_at_L16():
    """The issue's L = 16 grid: lam tau = 0.001, 0.01, 0.1 (lam = 0.5, 5, 50; tau = 0.002).

    Same prediction and tolerance as the L = 8 test (3 SE of the ratio + 2 % model error).
    Predicted ratios 0.94, 0.74, 0.55. About 4 minutes on one core.
    """
    L = 16
    ref = _run(L, "linear", 1e-3, seed=5, n_snap=150, therm=3000)
    xi_ref_th = massless_correlation_length(L, pair_jitter=ref["jitter"])
    var_th = lattice_speed_variance(L, g=1e-3, T=TAU, uniform_mode=False, dt=DT)
    print(f"ref: xi={ref['xi']:.4f}+-{ref['se']:.4f} th={xi_ref_th:.4f} var_th={var_th:.6f} {ref}")
    for lam in (0.5, 5.0, 50.0):
        m = _run(L, "marginal", lam, seed=6, n_snap=150, therm=3000)
        xi_m_th = marginal_correlation_length(lam, TAU, L, pair_jitter=m["jitter"], dt=DT)
        ratio, ratio_th = m["xi"] / ref["xi"], xi_m_th / xi_ref_th
        se = ratio * math.hypot(m["se"] / m["xi"], ref["se"] / ref["xi"])
        print(
            f"lam={lam}: xi={m['xi']:.4f} th={xi_m_th:.4f} "
            f"ratio={ratio:.4f}+-{se:.4f} th={ratio_th:.4f}"
        )
        assert abs(ratio - ratio_th) <= K_SE * se + HARTREE_MODEL_ERROR * ratio_th


def test_marginal_group_speed_sags_as_the_local_shift_predicts():
    """Marginal control's mean speed sits below v0 by ``marginal_drift`` (L = 8, tau = 0.05).

    ``lam = 1`` (Hartree ``g_eff`` ~ 0.74: the speed relaxes within a few time units), 50
    time units of thermalisation from the lattice, 150 measured, two seeds; the group speed
    is sampled every time unit and cut into 10 batches per seed for the standard error. The
    closure is Gaussian, so the test allows its stated 25 % model error
    (:func:`flockenv.theory.marginal_speed_shift`) plus 3 pooled SE; a wrong sign or a
    factor 2 in the -2.5 <delta^2>/v0^2 term fails.
    """
    from flockenv.theory import marginal_drift

    tau, lam, L = 0.05, 1.0, 8
    means, ses = [], []
    for seed in (0, 1):
        cfg = SimConfig(L=L, control="marginal", lam=lam, v0=V0, T=tau * V0**2, dt=DT, J=1.0)
        sim = Simulation(cfg, seed=seed)
        sim.step(5000)
        s = []
        for _ in range(150):
            sim.step(100)
            s.append(float(np.linalg.norm(sim.vel, axis=1).mean()) / V0)
        batches = np.asarray(s).reshape(N_BATCH, -1).mean(axis=1)
        means.append(float(np.mean(s)) - 1.0)
        ses.append(float(batches.std(ddof=1)) / math.sqrt(N_BATCH))
    measured = float(np.mean(means))
    se = math.sqrt(sum(e * e for e in ses)) / len(ses)
    predicted = marginal_drift(lam, tau * V0**2, (L, L, L), v0=V0)
    assert predicted < 0
    assert abs(measured - predicted) <= 0.25 * abs(predicted) + 3.0 * se, (measured, predicted, se)
