"""Impulse credit (``credit="impulse"``): the drift part against the flock without bird
``i``'s control impulse ``J_i = sum_t f_i h``; the correlation part is difference credit's.

The physical premise is tested too: the alignment term conserves ``sum_j v_j``, so a speed
kick given to one bird leaves that bird's own offset within a few decisions but stays in
the group speed (why the removal counterfactual misses it).
"""

import pickle

import numpy as np
import pytest

from flockenv.config import ConfigError
from flockenv.env import FlockEnvConfig, parallel_env
from flockenv.env import rewards as R

KW = dict(L=3, T=0.05, corr_every=4, max_cycles=40, substeps=5)


def _run(credit, actions, **kw):
    env = parallel_env(credit=credit, **{**KW, **kw})
    env.reset_array(seed=3)
    infos, rews = [], []
    for a in actions:
        _, r, _, _, info = env.step_array(a)
        infos.append(info)
        rews.append(r)
    return env, rews, infos


def _actions(n=27, steps=12, seed=0):
    rng = np.random.default_rng(seed)
    return [rng.uniform(-0.3, 0.3, n) for _ in range(steps)]


def test_impulse_is_the_applied_force_times_the_step_time():
    # Forces above a_max are clipped: the impulse counts what was applied.
    acts = _actions()
    acts[3] = np.full(27, 9.0)
    env, _, _ = _run("impulse", acts, a_max=0.5)
    h = KW["substeps"] * env.config.dt
    want = sum(np.clip(a, -0.5, 0.5) for a in acts) * h
    np.testing.assert_allclose(env._impulse, want, rtol=1e-13, atol=1e-17)


@pytest.mark.parametrize("tau", [0.0, 2.0])
@pytest.mark.parametrize("power", [1, 2])
def test_drift_part_is_the_impulse_counterfactual(tau, power):
    acts = _actions()
    env, rews, infos = _run("impulse", acts, drift_tau=tau, drift_power=power)
    info = infos[-1]
    n, w = env.n_birds, env.config.w_drift
    imp = env._impulse_avg if tau > 0 else env._impulse
    s = info["drift_speed"]
    v0 = env.config.v0
    d = abs((s - v0) / v0) ** power
    d_cf = np.abs((s - imp / n - v0) / v0) ** power
    np.testing.assert_allclose(info["credit_drift"], -n * w * (d - d_cf), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(rews[-1], info["credit_corr"] + info["credit_drift"])
    if tau > 0:
        # J_avg is the speeds' moving average applied to J (alpha = 1 - exp(-h / tau)),
        # starting from J = 0 at the reset; replayed here from the actions.
        h = KW["substeps"] * env.config.dt
        alpha = -np.expm1(-h / tau)
        j = avg = np.zeros(env.n_birds)
        for a in acts:
            j = j + np.clip(a, -env.config.a_max, env.config.a_max) * h
            avg = avg + alpha * (j - avg)
        np.testing.assert_allclose(env._impulse_avg, avg, rtol=1e-12, atol=1e-18)


def test_a_bird_that_never_acts_gets_no_drift_part():
    acts = _actions()
    for a in acts:
        a[::2] = 0.0
    _, _, infos = _run("impulse", acts)
    drift = infos[-1]["credit_drift"]
    assert np.all(drift[::2] == 0.0)
    assert np.all(drift[1::2] != 0.0)


def test_correlation_part_team_reward_and_physics_equal_difference_credit():
    acts = _actions()
    a, ra, ia = _run("impulse", acts)
    b, rb, ib = _run("difference", acts)
    c, rc, ic = _run("team", acts)
    np.testing.assert_array_equal(a.sim.vel, b.sim.vel)  # rewards never feed back
    np.testing.assert_array_equal(a.sim.vel, c.sim.vel)
    for x, y, z in zip(ia, ib, ic, strict=True):
        np.testing.assert_array_equal(x["credit_corr"], y["credit_corr"])
        assert x["team_reward"] == y["team_reward"]
        # Team credit takes xi from the plain pair pass, not the leave-one-out one.
        assert abs(x["team_reward"] - z["team_reward"]) < 1e-12
        assert "credit" not in x and a.config.credit == "impulse"


def test_sign_pushes_the_group_speed_back():
    # A flock driven fast by every bird: each bird that pushed forward is charged,
    # in proportion to its own impulse (power 1: the penalty is linear in s).
    n = 27
    acts = [np.linspace(0.05, 0.3, n) for _ in range(20)]
    env, _, infos = _run("impulse", acts, drift_power=1, max_cycles=40)
    info = infos[-1]
    assert info["drift_speed"] > env.config.v0
    drift = info["credit_drift"]
    assert np.all(drift < 0)
    np.testing.assert_allclose(drift, -env.config.w_drift * env._impulse / env.config.v0, rtol=1e-9)


def test_pickled_env_keeps_the_impulse():
    acts = _actions()
    env, _, _ = _run("impulse", acts[:7], drift_tau=2.0)
    twin = pickle.loads(pickle.dumps(env))
    r1 = env.step_array(acts[7])[1]
    r2 = twin.step_array(acts[7])[1]
    np.testing.assert_array_equal(r1, r2)


def test_reset_clears_the_impulse():
    env, _, _ = _run("impulse", _actions())
    assert np.any(env._impulse != 0)
    _, info = env.reset_array(seed=4)
    assert np.all(env._impulse == 0) and np.all(info["credit_drift"] == 0)


def test_pure_function_closed_form():
    imp = np.array([0.0, 0.3, -0.3])
    d = R.impulse_drift_credit(1.1, imp, 1.0, power=1)
    np.testing.assert_allclose(d, [0.1, 0.0, 0.2], rtol=0, atol=1e-15)
    np.testing.assert_allclose(R.impulse_drift_credit(1.1, imp, 1.0), [0.01, 0.0, 0.04])


def test_alignment_conserves_momentum_so_a_kick_stays_in_the_group_speed():
    """The premise: one bird's kick leaves its own offset but not the group speed.

    Paired runs (same seed, same noise: counter-based per bird) with and without a
    kick ``dv`` to bird 0, no speed control, no noise-free shortcuts. Exact identity:
    the alignment term conserves ``sum_j v_j``, so the summed velocity differs by the
    kick alone, to rounding. Consequence (tested loosely, from the relaxation rate
    ``~ J n_c`` with ``n_c ~ 6``): after 2 time units bird 0's own offset
    ``|v_0| - s`` keeps under 5 % of the kick while ``N (s - s')`` keeps over 80 %.
    """
    from flockenv.sim import SimConfig, Simulation

    cfg = SimConfig(L=4, T=1e-3, v0=0.1, control="external")
    base = Simulation(cfg, seed=11)
    base.step(500)
    st = base.get_state()
    a, b = Simulation(cfg, state=st), Simulation(cfg, state=st)
    kick = 0.005
    a.set_speed_force(np.zeros(64))
    f = np.zeros(64)
    f[0] = kick / cfg.dt
    b.set_speed_force(f)  # one step of force: |v_0| gains ~kick
    a.step(1)
    b.step(1)
    b.set_speed_force(np.zeros(64))
    dv = b.vel[0] - a.vel[0]
    np.testing.assert_allclose(b.vel.sum(axis=0) - a.vel.sum(axis=0), dv, rtol=0, atol=1e-14)
    a.step(200)
    b.step(200)
    np.testing.assert_allclose(b.vel.sum(axis=0) - a.vel.sum(axis=0), dv, rtol=0, atol=1e-13)
    sa, sb = np.linalg.norm(a.vel, axis=1), np.linalg.norm(b.vel, axis=1)
    own = ((sb[0] - sb.mean()) - (sa[0] - sa.mean())) / kick
    group = 64 * (sb.mean() - sa.mean()) / kick
    assert abs(own) < 0.05
    assert group > 0.8


# ------------------------------------------------------------ bad inputs
def test_impulse_credit_needs_the_exact_correlation():
    with pytest.raises(ConfigError, match=r"credit='impulse'.*corr_method='exact'"):
        FlockEnvConfig(credit="impulse", corr_method="fast")


def test_impulse_is_serialised_and_listed():
    cfg = FlockEnvConfig(credit="impulse", L=3)
    assert FlockEnvConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ConfigError, match=r"must be one of.*'impulse'"):
        FlockEnvConfig(credit="Impulse")


def test_parallel_api():
    from pettingzoo.test import parallel_api_test

    parallel_api_test(parallel_env(credit="impulse", L=3, max_cycles=20), num_cycles=30)
