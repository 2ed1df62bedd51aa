"""Difference credit (``credit="difference"``): exact leave-one-out rewards ``N D_i``.

``D_i = G(z) - G(z_-i)`` with ``z_-i`` the flock without bird ``i`` (removal). The
fast path (one pair pass, :mod:`flockenv.observables.leave_one_out`) is checked
against the definition (``G`` recomputed from scratch without bird ``i``).
"""

import hashlib

import numpy as np
import pytest

from flockenv.config import ConfigError
from flockenv.env import FlockEnvConfig, parallel_env
from flockenv.env import rewards as R
from flockenv.observables import _loo_kernels as K
from flockenv.observables.correlation import (
    correlation_length,
    speed_correlation_counts,
    speed_fluctuations,
)
from flockenv.observables.leave_one_out import leave_one_out_xi, leave_one_out_xi_bruteforce
from flockenv.sim import SimConfig, Simulation

CASES = [
    pytest.param(dict(L=3), id="N27-metric"),
    pytest.param(dict(L=3, interaction="topological", v0_spread=0.2), id="N27-topo-spread"),
    pytest.param(dict(L=4, v0_spread=0.2), id="N64-metric-spread"),
    pytest.param(dict(L=4, interaction="topological"), id="N64-topo"),
]


def _state(kw, steps=200, seed=1):
    """A fluctuating state: marginal control, some noise, a few hundred steps."""
    sim = Simulation(SimConfig(T=0.05, control="marginal", lam=0.1, **kw), seed=seed)
    sim.step(steps)
    return sim.pos.copy(), sim.vel.copy(), np.array(sim.v0)


def _team_bruteforce(pos, vel, v0, cfg):
    """G of a flock from scratch, the env's definition (exact C(r), its pair rule)."""
    box = cfg.sim_config().box_array
    n = pos.shape[0]
    edges, num, cnt = speed_correlation_counts(pos, vel, box, dr=cfg.corr_dr, method="exact")
    C = np.full(num.shape, np.nan)
    np.divide(num, cnt, out=C, where=cnt > 0)
    mp = max(1, int(np.ceil(cfg.corr_min_pairs * n)))
    xi, _ = correlation_length(0.5 * (edges[:-1] + edges[1:]), C, cnt, mp)
    xi = xi if np.isfinite(xi) else 0.0
    speed = np.linalg.norm(vel, axis=1)
    d = (speed.mean() - v0.mean()) / v0.mean()
    return cfg.w_corr * xi / np.max(box) - cfg.w_drift * d * d


# ------------------------------------------------------------ the kernel
@pytest.mark.parametrize("kw", CASES)
def test_leave_one_out_xi_matches_bruteforce(kw):
    pos, vel, _ = _state(kw)
    box = SimConfig(**kw).box_array
    n = pos.shape[0]
    fast = leave_one_out_xi(pos, vel, box, 0.25, 3, 3)
    xi_b, r0_b = leave_one_out_xi_bruteforce(pos, vel, box, 0.25, 3)
    np.testing.assert_allclose(fast.xi_loo, xi_b, rtol=0, atol=1e-10)
    assert np.array_equal(np.isnan(fast.r0_loo), np.isnan(r0_b))
    np.testing.assert_allclose(fast.r0_loo, r0_b, rtol=0, atol=1e-10, equal_nan=True)
    # The full-flock sums are the all-pairs estimator's (counts bit for bit).
    edges, num, cnt = speed_correlation_counts(pos, vel, box, dr=0.25, method="exact")
    assert np.array_equal(fast.n_pairs, cnt)
    np.testing.assert_allclose(fast.numerator, num, rtol=0, atol=1e-12)
    assert fast.xi_loo.shape == (n,) and np.all(np.isfinite(fast.xi_loo))


def test_xi_twin_matches_correlation_length_on_random_curves():
    rng = np.random.default_rng(0)
    r = 0.125 + 0.25 * np.arange(12)
    for trial in range(400):
        C = np.cumsum(rng.normal(-0.2, 0.5, r.size)) + rng.normal(0.5, 0.5)
        cnt = rng.integers(0, 6, r.size)
        mp = int(rng.integers(1, 4))
        C[cnt == 0] = np.nan
        want = correlation_length(r, C, cnt, mp)
        ok = np.isfinite(C) & (cnt >= mp)
        rr = np.zeros(r.size)
        cc = np.zeros(r.size)
        m = int(ok.sum())
        rr[:m], cc[:m] = r[ok], C[ok]
        got = K.xi_of_samples(rr, cc, m)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14, err_msg=str(trial))


def test_kernel_is_thread_independent():
    from numba import get_num_threads, set_num_threads

    pos, vel, _ = _state(dict(L=4))
    box = SimConfig(L=4).box_array
    old = get_num_threads()
    try:
        set_num_threads(1)
        one = leave_one_out_xi(pos, vel, box)
        set_num_threads(old)
        many = leave_one_out_xi(pos, vel, box)
    finally:
        set_num_threads(old)
    assert np.array_equal(one.xi_loo, many.xi_loo) and np.array_equal(one.numerator, many.numerator)


@pytest.mark.parametrize("kw", [dict(L=3), dict(L=6), dict(L=4, interaction="topological")])
def test_serial_and_threaded_loo_kernels_give_the_same_bits(kw):
    # Flocks up to correlation.SERIAL_MAX_N run the single-threaded compilations.
    pos, vel, _ = _state(kw, steps=50)
    box = SimConfig(L=kw["L"]).box_array
    w = speed_fluctuations(vel)
    nbins = 14
    args = (pos, w, box, 4.0, nbins, np.inf)
    (p1, q1), (p2, q2) = K.partner_sums(*args), K.partner_sums_serial(*args)
    assert np.array_equal(p1, p2) and np.array_equal(q1, q2)
    a, pc, t = K.bin_totals(p1, q1, w)
    r = 0.25 * (np.arange(nbins) + 0.5)
    x1, r1 = K.loo_xi(r, a, pc, t, p1, q1, w, 3)
    x2, r2 = K.loo_xi_serial(r, a, pc, t, p1, q1, w, 3)
    np.testing.assert_array_equal(x1, x2)
    np.testing.assert_array_equal(r1, r2)


# ------------------------------------------------------------ the reward function
@pytest.mark.parametrize("kw", CASES)
def test_difference_reward_is_g_minus_g_without_bird_i(kw):
    cfg = FlockEnvConfig(credit="difference", **kw)
    pos, vel, v0 = _state(kw)
    n = pos.shape[0]
    d = R.difference_reward(pos, vel, v0, cfg)
    g = _team_bruteforce(pos, vel, v0, cfg)
    assert abs(d.team - g) < 1e-10
    keep = np.ones(n, dtype=bool)
    for i in range(n):
        keep[i] = False
        g_i = _team_bruteforce(pos[keep], vel[keep], v0[keep], cfg)
        keep[i] = True
        assert abs(d.team_loo[i] - g_i) < 1e-10, i
        assert abs(d.reward[i] / n - (g - g_i)) < 1e-10, i
    # Both terms matter here (a test of each, not of their sum only).
    assert np.ptp(d.corr) > 1e-4 and np.ptp(d.drift) > 1e-6
    np.testing.assert_array_equal(d.reward, d.corr + d.drift)


@pytest.mark.parametrize("kw", CASES)
def test_difference_reward_is_factored(kw):
    """Changing only bird i's velocity moves D_i exactly as much as G."""
    cfg = FlockEnvConfig(credit="difference", **kw)
    pos, vel, v0 = _state(kw)
    n = pos.shape[0]
    base = R.difference_reward(pos, vel, v0, cfg)
    rng = np.random.default_rng(3)
    for i in (0, 5, n - 1):
        for factor in (0.9, 1.03, 1.2):
            v = vel.copy()
            rot = rng.normal(0, 0.05, 3)
            v[i] = factor * (vel[i] + np.cross(rot, vel[i]))
            new = R.difference_reward(pos, v, v0, cfg)
            dg = new.team - base.team
            dd = (new.reward[i] - base.reward[i]) / n
            assert abs(dd - dg) < 1e-10, (i, factor)
            assert abs(new.team_loo[i] - base.team_loo[i]) < 1e-12


def test_drift_credit_closed_form():
    rng = np.random.default_rng(1)
    speed = rng.uniform(0.8, 1.2, 50)
    v0 = rng.uniform(0.9, 1.1, 50)
    d, d_loo = R.drift_credit(speed, float(speed.mean()), v0)
    for i in (0, 17, 49):
        o = np.delete(np.arange(50), i)
        want = ((speed[o].mean() - v0[o].mean()) / v0[o].mean()) ** 2
        assert abs(d_loo[i] - want) < 1e-14
    assert abs(d - ((speed.mean() - v0.mean()) / v0.mean()) ** 2) < 1e-15


# ------------------------------------------------------------ the env
def test_env_difference_rewards_match_the_pure_function_and_hold_xi():
    kw = dict(L=4, T=0.05, v0_spread=0.1, corr_every=4, max_cycles=20)
    env = parallel_env(credit="difference", **kw)
    obs, info = env.reset_array(seed=2)
    assert env.config.credit == "difference" and "credit" not in info  # infos: numbers only
    rng = np.random.default_rng(0)
    corr_in_force = info["credit_corr"]
    for t in range(1, 13):
        obs, rew, term, trunc, info = env.step_array(rng.uniform(-0.3, 0.3, env.n_birds))
        assert rew.shape == (64,) and rew.dtype == np.float64
        np.testing.assert_array_equal(rew, info["credit_corr"] + info["credit_drift"])
        pure = R.difference_reward(env.sim.pos, env.sim.vel, env._v0, env.config)
        np.testing.assert_allclose(info["credit_drift"], pure.drift, rtol=0, atol=1e-12)
        assert abs(info["team_reward"] - (info["corr_term"] + info["drift_term"])) < 1e-15
        if t % 4 == 0:  # a refresh: everything is the pure function's
            np.testing.assert_allclose(rew, pure.reward, rtol=0, atol=1e-12)
            assert abs(info["team_reward"] - pure.team) < 1e-12
            corr_in_force = info["credit_corr"]
        else:  # held like xi itself
            np.testing.assert_array_equal(info["credit_corr"], corr_in_force)


def test_env_difference_team_reward_equals_team_credit():
    kw = dict(L=3, T=0.05, corr_every=2, max_cycles=10)
    a, b = parallel_env(**kw), parallel_env(credit="difference", **kw)
    oa, ia = a.reset_array(seed=5)
    ob, ib = b.reset_array(seed=5)
    assert a.config.credit == "team" and "credit" not in ia and "credit_corr" not in ia
    for _ in range(6):
        act = np.full(27, 0.05)
        oa, ra, *_, ia = a.step_array(act)
        ob, rb, *_, ib = b.step_array(act)
        np.testing.assert_array_equal(oa, ob)  # rewards never feed back into the physics
        assert abs(ia["team_reward"] - ib["team_reward"]) < 1e-12
        assert np.all(ra == ia["team_reward"])


def test_dict_api_shares_one_info_object():
    env = parallel_env(L=3, credit="difference", max_cycles=3)
    env.reset(seed=0)
    obs, rew, term, trunc, infos = env.step({a: np.zeros(1) for a in env.agents})
    first = infos["bird_0"]
    assert all(infos[a] is first for a in env.agents)
    vals = np.array([rew[a] for a in env.agents])
    np.testing.assert_array_equal(vals, first["credit_corr"] + first["credit_drift"])


def test_unstable_step_charges_every_bird():
    env = parallel_env(L=3, credit="difference", max_speed_factor=1.05, a_max=5.0)
    env.reset_array(seed=0)
    for _ in range(50):
        obs, rew, term, trunc, info = env.step_array(np.full(27, 5.0))
        if term:
            break
    assert term
    np.testing.assert_allclose(
        rew, info["credit_corr"] + info["credit_drift"] - env.config.unstable_penalty
    )


def test_pickled_env_keeps_the_held_counterfactual():
    import pickle

    env = parallel_env(L=3, credit="difference", corr_every=5, max_cycles=20)
    env.reset_array(seed=1)
    for _ in range(7):
        env.step_array(np.full(27, 0.1))
    twin = pickle.loads(pickle.dumps(env))
    r1 = env.step_array(np.full(27, 0.1))[1]
    r2 = twin.step_array(np.full(27, 0.1))[1]
    np.testing.assert_array_equal(r1, r2)


# ------------------------------------------------------------ team credit unchanged
#: sha256 (first 16 hex digits) of a seeded team-credit episode. First recorded before
#: ``credit`` existed (the script below, run on the code of that time); re-recorded
#: whenever the engine's noise changed, in a commit that changed nothing else the
#: episode depends on: when the Box-Muller angle became a polynomial (normals changed
#: by < 3e-15: the float64 rewards changed in the last bits, the float32 observations
#: not; the commit before gave the old digests, ``metric_rew`` was ``aecbd492ea3f8217``),
#: and when the ziggurat replaced Box-Muller (new normals, so every digest changed;
#: the commit before gave ``metric_rew`` ``260e567fbac83e8d``). So the reward options
#: leave team credit bit for bit as it was.
TEAM_DIGESTS = {
    "metric_obs": "d11f1a67bb054b5b",
    "metric_rew": "426b5d50cd64fe6d",
    "metric_team": "6a0d35f62e172f7f",
    "topo_obs": "25987de9cd872383",
    "topo_rew": "8e6b34bbbf3afe2b",
    "topo_team": "14fd8a970fffdf4c",
}


def test_team_credit_is_bit_for_bit_unchanged():
    cases = {
        "metric": dict(L=4, max_cycles=30, corr_every=5, T=0.05, v0_spread=0.1),
        "topo": dict(L=3, max_cycles=30, corr_every=3, interaction="topological", w_ind=0.5),
    }
    for name, kw in cases.items():
        env = parallel_env(**kw)
        obs, _ = env.reset_array(seed=7)
        rng = np.random.default_rng(1)
        obs_t, rew_t, team_t = [obs], [], []
        for _ in range(30):
            o, r, _, _, inf = env.step_array(rng.uniform(-0.5, 0.5, env.n_birds))
            obs_t.append(o)
            rew_t.append(r)
            team_t.append(inf["team_reward"])
        got = {
            f"{name}_obs": np.array(obs_t),
            f"{name}_rew": np.array(rew_t),
            f"{name}_team": np.array(team_t),
        }
        for key, arr in got.items():
            digest = hashlib.sha256(np.ascontiguousarray(arr).tobytes()).hexdigest()[:16]
            assert digest == TEAM_DIGESTS[key], key


def test_team_is_the_default_and_not_serialised():
    assert FlockEnvConfig().credit == "team"
    assert "credit" not in FlockEnvConfig().to_dict()
    cfg = FlockEnvConfig(credit="difference", L=3)
    assert cfg.to_dict()["credit"] == "difference"
    assert FlockEnvConfig.from_dict(cfg.to_dict()) == cfg
    assert FlockEnvConfig.from_yaml(None, ["credit=difference", "L=3"]).credit == "difference"


# ------------------------------------------------------------ bad inputs
@pytest.mark.parametrize("bad", ["Difference", "individual", "", 1, None])
def test_unknown_credit_names_the_option_and_valid_values(bad):
    with pytest.raises(ConfigError, match=r"credit=.*must be one of.*'team'.*'difference'"):
        FlockEnvConfig(credit=bad)


def test_difference_credit_rejects_the_fft_estimator():
    with pytest.raises(ConfigError, match=r"credit='difference'.*corr_method='exact'"):
        FlockEnvConfig(credit="difference", corr_method="fast")
    # "auto" means FFT above N = 8192 (L = 21: N = 9261).
    with pytest.raises(ConfigError, match=r"credit='difference'.*'auto'.*corr_method='exact'"):
        FlockEnvConfig(credit="difference", L=21)
    assert FlockEnvConfig(credit="difference", L=21, corr_method="exact").N == 9261
    with pytest.raises(ConfigError, match="credit"):
        parallel_env(credit="difference", corr_method="fast")
