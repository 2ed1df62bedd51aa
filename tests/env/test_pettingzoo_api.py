"""PettingZoo's own conformance tests plus the checks they leave out (multi-step seeds)."""

import pickle
import warnings

import numpy as np
import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
)

from flockenv import flock_v0
from flockenv.env import parallel_env


def test_parallel_api_test():
    # parallel_api_test assigns env.max_cycles = num_cycles: the env honours it.
    env = parallel_env(L=3)
    parallel_api_test(env, num_cycles=120)
    assert env.max_cycles == 120


def test_parallel_seed_test():
    parallel_seed_test(lambda: parallel_env(L=3, max_cycles=60), num_cycles=60)


def test_max_cycles_test():
    max_cycles_test(flock_v0)


def test_aec_api_test():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        api_test(flock_v0.env(L=3, max_cycles=40), num_cycles=40)
    # Any warning of the API test is a conformance remark: there must be none.
    assert not [str(w.message) for w in caught if "pettingzoo" in str(w.filename)]


def test_render_test_headless():
    render_test(lambda render_mode=None: flock_v0.env(L=3, render_mode=render_mode))


def test_spaces_are_built_once():
    env = parallel_env(L=3)
    a, b = env.possible_agents[0], env.possible_agents[-1]
    assert env.observation_space(a) is env.observation_space(a)
    assert env.action_space(a) is env.action_space(b)
    assert env.possible_agents == [f"bird_{i}" for i in range(27)]


def _rollout(env, seed, steps):
    obs, _ = env.reset(seed=seed)
    for i, agent in enumerate(env.agents):
        env.action_space(agent).seed(100 + i)
    out = [obs]
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        actions = {a: rng.uniform(-1, 1, size=1).astype(np.float32) for a in env.agents}
        obs, rew, term, trunc, info = env.step(actions)
        out.append((obs, rew, term, trunc, info))
        if not env.agents:
            break
    return out


def _same(x, y):
    if isinstance(x, dict):
        return x.keys() == y.keys() and all(_same(x[k], y[k]) for k in x)
    if isinstance(x, tuple | list):
        return len(x) == len(y) and all(_same(a, b) for a, b in zip(x, y, strict=True))
    if isinstance(x, np.ndarray):
        return x.dtype == y.dtype and np.array_equal(x, y)
    return x == y


def test_multi_step_determinism():
    # PettingZoo's seed test only compares the first step; compare 300, exactly.
    a = _rollout(parallel_env(L=4, corr_every=7), 5, 300)
    b = _rollout(parallel_env(L=4, corr_every=7), 5, 300)
    assert len(a) == len(b) == 301
    assert all(_same(x, y) for x, y in zip(a, b, strict=True))
    c = _rollout(parallel_env(L=4, corr_every=7), 6, 5)
    assert not _same(a[1][0], c[1][0])


def test_reset_without_seed_continues_the_seeded_stream():
    e1, e2 = parallel_env(L=3), parallel_env(L=3)
    e1.reset(seed=1)
    e2.reset(seed=1)
    o1, _ = e1.reset()
    o2, _ = e2.reset()
    e1.step(dict.fromkeys(e1.agents, np.zeros(1, np.float32)))
    e2.step(dict.fromkeys(e2.agents, np.zeros(1, np.float32)))
    np.testing.assert_array_equal(e1.sim.vel, e2.sim.vel)


def test_pickle_round_trip_mid_episode():
    env = parallel_env(L=4, corr_every=5, max_cycles=100)
    env.reset(seed=2)
    force = np.linspace(-0.5, 0.5, env.n_birds)
    for _ in range(10):
        env.step_array(force)
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(30):
        o1, r1, *_rest1, i1 = env.step_array(force)
        o2, r2, *_rest2, i2 = clone.step_array(force)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        assert i1 == i2
    fresh = pickle.loads(pickle.dumps(parallel_env(L=3, T=0.02)))
    assert fresh.config.T == 0.02 and fresh.sim is None


@pytest.mark.parametrize("policy", ["uniform", "full_throttle", "brake"])
def test_observations_stay_in_bounds_over_long_episodes(policy):
    features = [
        "nbr_speed",
        "speed_diff",
        "alignment",
        "nbr_count",
        "mean_speed",
        "polarization",
        "time",
    ]
    env = parallel_env(L=3, features=features, max_cycles=3000, T=0.05, a_max=2.0)
    space = env.observation_space("bird_0")
    obs, _ = env.reset_array(seed=0)
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(3000):
        a = {
            "uniform": rng.uniform(-2, 2, env.n_birds),
            "full_throttle": np.full(env.n_birds, 2.0),
            "brake": np.full(env.n_birds, -2.0),
        }[policy]
        obs, _, term, trunc, _ = env.step_array(a)
        assert obs.dtype == space.dtype
        assert np.all(obs >= space.low) and np.all(obs <= space.high)
        worst = max(worst, float(obs[:, 0].max()))
        if term or trunc:
            break
    assert all(space.contains(row) for row in obs)
    if policy == "full_throttle":
        assert worst == space.high[0]  # speeds ran past the clip bound: it was exercised
