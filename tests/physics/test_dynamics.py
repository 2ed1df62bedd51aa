"""Physics validation of the engine: each test asserts a number from theory or an identity.

Tolerances come from the statistics of the run (standard errors from independent
samples or batch means), not from tuning. Each test's docstring gives the theory.
"""

import numpy as np
import pytest

from flockenv.observables.correlation import SpeedCorrelation
from flockenv.observables.order import adjacency, polarization
from flockenv.sim import SimConfig, Simulation
from flockenv.sim.space import minimum_image
from flockenv.theory import (
    linear_mean_speed_moments,
    linear_typical_speed,
    marginal_mean_speed_moments,
)

pytestmark = pytest.mark.physics


def test_free_velocity_and_position_diffusion():
    """J = 0, no control: v(n) - v(0) = sigma sum_{m<n} z_m  =>  Var = 2 T dt n per component.

    Positions use the OLD velocity (Methods): x(n) - x(0) - n dt v(0) = dt sigma sum_m (n-1-m) z_m,
    so Var = (dt sigma)^2 (n-1) n (2n-1) / 6. (Updating x with the new velocity would give
    n (n+1) (2n+1) / 6: 35 % more at n = 10, far outside the tolerance.)
    """
    cfg = SimConfig(L=16, J=0.0, control="none", T=0.05, dt=0.01)
    sim = Simulation(cfg, seed=7)
    x0, v0 = np.array(sim.pos), np.array(sim.vel)
    n = 10
    sim.step(n)
    dv = np.asarray(sim.vel) - v0
    dx = minimum_image(np.asarray(sim.pos) - x0 - n * cfg.dt * v0, sim.box)
    m = dv.size  # 3 N independent Gaussian samples
    var_v = 2 * cfg.T * cfg.dt * n
    var_x = (cfg.dt * cfg.noise_std) ** 2 * (n - 1) * n * (2 * n - 1) / 6
    # Sample variance of m normals: relative standard error sqrt(2/m); allow 5 sigma.
    tol = 5 * np.sqrt(2 / m)
    assert abs(dv.var() / var_v - 1) < tol
    assert abs(dx.var() / var_x - 1) < tol
    assert abs(dv.mean()) < 5 * np.sqrt(var_v / m)


def _speed_series(cfg, seed, relax_steps, n_samples, every):
    sim = Simulation(cfg, seed=seed)
    sim.step(relax_steps)
    s = np.empty(n_samples)
    phi = np.empty(n_samples)
    for k in range(n_samples):
        sim.step(every)
        v = np.asarray(sim.vel)
        s[k] = np.linalg.norm(v, axis=1).mean()
        phi[k] = polarization(v)
    return s, phi


def _batch_se(x, n_batches=20):
    """Standard errors of the mean and of the std from batch means (batches >> tau)."""
    b = x[: len(x) // n_batches * n_batches].reshape(n_batches, -1)
    se_mean = b.mean(1).std(ddof=1) / np.sqrt(n_batches)
    se_std = b.std(1).std(ddof=1) / np.sqrt(n_batches)
    return se_mean, se_std


@pytest.mark.parametrize("L,run_time", [(3, 20000.0), (4, 12000.0)], ids=["N27", "N64"])
def test_linear_control_group_speed_matches_eq6(L, run_time):
    """Eq. (6): P(s) ~ s^2 exp[-(N g / T)(s - v0)^2]; its mean and std vs the simulated s(t).

    g = 0.014, T = 0.1 gives s_typical = 1.22 v0 (N = 27) and 1.10 v0 (N = 64), eq. (7): the
    entropic drift is 10-20 standard errors, so agreement is a real test. Runs cover
    ~560 and ~340 relaxation times 1/(2g) of the uniform speed mode; standard errors
    from 20 batch means. Tolerance: 4 standard errors (plus nothing).
    """
    g, T, v0, dt = 0.014, 0.1, 1.0, 0.01
    cfg = SimConfig(L=L, control="linear", g=g, T=T, dt=dt, v0=v0)
    tau = 1 / (2 * g)
    every = 100
    s, phi = _speed_series(cfg, 1, int(5 * tau / dt), int(run_time / dt / every), every)
    mean_th, std_th = linear_mean_speed_moments(cfg.N, g, T, v0)
    assert linear_typical_speed(cfg.N, g, T, v0) >= 1.1 * v0
    se_mean, se_std = _batch_se(s)
    assert se_mean < 0.2 * (mean_th - v0)  # the run resolves the drift
    assert abs(s.mean() - mean_th) < 4 * se_mean, (s.mean(), mean_th, se_mean)
    assert abs(s.std() - std_th) < 4 * se_std, (s.std(), std_th, se_std)
    assert phi.mean() > 0.95  # ordered flock, as the theory assumes


@pytest.mark.parametrize("L", [3, 4], ids=["N27", "N64"])
def test_marginal_control_keeps_group_speed_near_v0(L):
    """Same N and T as the eq. (6) test: marginal control keeps s within a few % of v0.

    The marginal P(s) predicts a mean within 0.3 % of v0 here (computed below); reference
    runs measured a ~1 % deficit from individual-speed fluctuations. We assert |s/v0 - 1| < 3 %
    (against +22 % / +11 % for linear g = 0.014) and a run precise enough to tell.
    """
    lam, T, v0 = 1.0, 0.1, 1.0
    cfg = SimConfig(L=L, control="marginal", lam=lam, T=T, dt=0.01)
    s, _ = _speed_series(cfg, 2, 2000, 400, 100)
    mean_th, _ = marginal_mean_speed_moments(cfg.N, lam, T, v0)
    assert abs(mean_th / v0 - 1) < 0.01
    se_mean, _ = _batch_se(s)
    assert se_mean < 0.005
    assert abs(s.mean() / v0 - 1) < 0.03, s.mean()


def test_linear_stiff_control_bulk_correlation_length():
    """Linear g = 1 at L = 16 >> xi: xi saturates at the bulk value of eq. (5).

    Eq. (5) is xi = r1 sqrt(J n_c / g) up to an O(1) factor. For the Methods force the
    continuum limit of d(dv_i)/dt = -J sum_j n_ij (dv_i - dv_j) - 2 g dv_i is
    J (sum_j r_ij^2 / 6) Lap(dv) - 2 g dv (Taylor expansion, isotropic neighbours), i.e.
    xi^2 = J <sum_j n_ij r_ij^2> / (12 g) = (r1^2 J n_c / g) * (<r^2> / (12 r1^2)).
    We measure <sum_j n_ij r_ij^2> on the same snapshots and assert eq. (17)'s xi within a
    factor of 2 of that bulk value, and far below the scale-free L/9.
    """
    g = 1.0
    cfg = SimConfig(L=16, control="linear", g=g, T=0.05, dt=0.01)
    sim = Simulation(cfg, seed=3)
    sim.step(3000)
    xis, m2s = [], []
    for _ in range(8):
        sim.step(200)
        pos = np.asarray(sim.pos)
        xis.append(SpeedCorrelation(dr=0.25).compute(pos, sim.vel, sim.box).xi)
        off, nb = adjacency(pos, sim.box, cfg.r_c)
        rows = np.repeat(np.arange(sim.N), np.diff(off))
        m2s.append((minimum_image(pos[nb] - pos[rows], sim.box) ** 2).sum() / sim.N)
    xi_bulk = np.sqrt(cfg.J * np.mean(m2s) / (12 * g))
    xi = np.mean(xis)
    assert 0.5 < xi / xi_bulk < 2.0, (xi, xi_bulk)
    assert xi < 0.5 * cfg.L / 9
