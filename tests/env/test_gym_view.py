"""The centralised Gymnasium view flockenv/Flock-v0: Gymnasium's and SB3's env checkers."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

from flockenv.env import ENV_ID, FlockGymEnv, register_envs


def test_gymnasium_check_env_passes_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(FlockGymEnv(L=3, max_cycles=50), skip_render_check=True)


def test_registered_make():
    register_envs()
    register_envs()  # idempotent
    env = gym.make(ENV_ID, L=3, max_cycles=7)
    obs, info = env.reset(seed=0)
    assert obs.shape == (27, 5) and env.action_space.shape == (27,)
    for _ in range(7):
        obs, rew, term, trunc, info = env.step(env.action_space.sample())
    assert trunc and not term and isinstance(rew, float)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped)


def test_sb3_check_env_flat_is_clean():
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3.check_env(FlockGymEnv(L=3, flatten=True, max_cycles=40), warn=True)


def test_sb3_check_env_matrix_obs_only_warns_about_shape():
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3.check_env(FlockGymEnv(L=3, max_cycles=40), warn=True)
    messages = [str(w.message) for w in caught]
    assert messages and all("unconventional shape" in m for m in messages), messages


def test_actions_are_normalised_by_default():
    env = FlockGymEnv(L=3, a_max=2.0, T=0.0, J=0.0)
    env.reset(seed=0)
    env.step(np.full(27, 0.5, np.float32))  # force 1.0 along v_hat for one step
    np.testing.assert_allclose(np.linalg.norm(env.par_env.sim.vel, axis=1), 1.0 + 0.01)
    raw = FlockGymEnv(L=3, a_max=2.0, normalize_actions=False)
    assert raw.action_space.high[0] == 2.0
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))
