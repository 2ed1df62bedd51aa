"""flock_v2: flock_v1's task with its evaluation protocol as defaults; config.L; Gymnasium ids."""

import hashlib

import gymnasium as gym
import numpy as np
import pytest

import flockenv
from flockenv import flock_v1, flock_v2
from flockenv.env.config import (
    FLOCK_V1_DEFAULTS,
    FLOCK_V2_DEFAULTS,
    FLOCK_V2_EPISODE,
    FLOCK_V2_THERMALIZE,
    TASKS,
    FlockEnvConfig,
    episode_steps,
    with_task,
)
from flockenv.env.gym_env import ENV_IDS, FlockGymEnv

#: The protocol fields v2 sets over v1 (everything else is v1's physics and reward).
PROTOCOL = {
    "substeps": 10,
    "corr_every": 10,
    "corr_method": "exact",
    "warm_start": "marginal",
    "warm_start_lam": 0.01,
    "warm_start_time": 200.0,
    "max_cycles": 2002,
}

#: sha256[:16] of flock_v1 episodes (20 steps of uniform random forces in [-0.05, 0.05],
#: reset seed 3, forces from default_rng(2)) computed before config.L reported the box's
#: side: the obs and reward arrays must stay bit for bit the same.
V1_DIGESTS = {
    "default": ("a4a6e90d4b27cdc6", "2525fc2519cf547c"),
    "box": ("e4de11b2d3b3081c", "3d60e680b80851df"),
    "warm": ("6fdee16acd38b641", "d2d809806d76b615"),
}
V1_CASES = {
    "default": {"max_cycles": 20},
    "box": {"box": [8, 3, 3], "max_cycles": 20, "corr_every": 5},
    "warm": {
        "box": [8, 3, 3],
        "max_cycles": 20,
        "corr_every": 5,
        "warm_start": "marginal",
        "warm_start_lam": 0.01,
        "warm_start_time": 5.0,
    },
}


def _digest(arrays):
    return hashlib.sha256(np.ascontiguousarray(np.array(arrays)).tobytes()).hexdigest()[:16]


def _episode(env, steps, seed=3, scale=0.05):
    obs, _ = env.reset_array(seed=seed)
    rng = np.random.default_rng(2)
    obs_t, rew_t = [obs], []
    for _ in range(steps):
        o, r, *_ = env.step_array(rng.uniform(-scale, scale, env.n_birds))
        obs_t.append(o)
        rew_t.append(r)
    return obs_t, rew_t


# ------------------------------------------------------------------- v2 defaults
def test_v2_defaults_are_v1_plus_the_protocol():
    assert FLOCK_V2_DEFAULTS == {**FLOCK_V1_DEFAULTS, **PROTOCOL}
    assert TASKS["flock_v2"] is FLOCK_V2_DEFAULTS
    cfg = flock_v2.config()
    for key, value in FLOCK_V2_DEFAULTS.items():
        expected = tuple(value) if key == "box" else value
        assert getattr(cfg, key) == expected, key
    # The physics and reward are v1's, field by field.
    v1 = flock_v1.config()
    for key in set(FlockEnvConfig.__dataclass_fields__) - set(PROTOCOL):
        assert getattr(cfg, key) == getattr(v1, key), key


def test_the_protocol_constants_are_the_flock_v1_evaluations_in_steps_of_ten():
    from baselines.evaluate.config import load_config

    v1 = load_config("configs/eval/flock_v1.yaml")
    ratio = FLOCK_V2_DEFAULTS["substeps"]
    assert FLOCK_V2_EPISODE == {
        "min_steps": v1.episode.min_steps // ratio,
        "max_steps": v1.episode.max_steps // ratio,
        "particle_steps": v1.episode.particle_steps / ratio,
    }
    thermalize = {k: getattr(v1.thermalize, k) for k in FLOCK_V2_THERMALIZE}
    assert FLOCK_V2_THERMALIZE == thermalize
    # xi every time unit in both; the same episode times at the task's sizes.
    assert v1.env_config(3, v1.controllers[0], 0, 1).corr_every == 100
    for n in (27, 1024):
        assert episode_steps(n, **FLOCK_V2_EPISODE) * ratio == v1.episode.steps(n)


@pytest.mark.parametrize(
    "kwargs,cycles",
    [
        ({}, 2002),  # 64 x 4 x 4: 200.2 time units
        ({"L": 3}, 20_000),  # 2000 time units
        ({"box": [32, 4, 4]}, 4004),
        ({"L": 16}, 2000),  # clipped at min_steps
        ({"L": 3, "max_cycles": 7}, 7),  # given: kept
        ({"box": [64, 4, 4], "max_cycles": 50}, 50),
    ],
)
def test_v2_max_cycles_follows_the_flock_unless_given(kwargs, cycles):
    cfg = flock_v2.config(**kwargs)
    assert cfg.max_cycles == cycles
    assert flock_v2.parallel_env(**kwargs).max_cycles == cycles
    assert FlockEnvConfig.from_dict(with_task("flock_v2", kwargs)).max_cycles == cycles


def test_v1_and_v0_max_cycles_do_not_follow_the_flock():
    assert flock_v1.config(L=3).max_cycles == 20_000 == flock_v1.config().max_cycles
    assert FlockEnvConfig.from_dict(with_task("flock_v0", {"L": 3})).max_cycles == 1000


def test_v2_is_the_v1_env_with_the_protocol_spelled_out_bit_for_bit():
    short = {"L": 3, "warm_start_time": 2.0, "max_cycles": 30}
    v2 = flock_v2.parallel_env(**short)
    v1 = flock_v1.parallel_env(**{**PROTOCOL, **short})
    assert v2.metadata["name"] == "flock_v2" and v1.metadata["name"] == "flock_v1"
    assert v2.config == v1.config
    o2, r2 = _episode(v2, 30, scale=0.02)
    o1, r1 = _episode(v1, 30, scale=0.02)
    assert _digest(o2) == _digest(o1) and _digest(r2) == _digest(r1)
    assert v2.sim.t == pytest.approx(30 * 10 * 0.01)  # ten physics steps per decision


def test_v2_starts_from_a_thermalised_flock():
    env = flock_v2.parallel_env(L=3, warm_start_time=2.0)
    env.reset_array(seed=0)
    lattice = flock_v1.parallel_env(L=3)
    lattice.reset_array(seed=0)
    speeds = np.linalg.norm(env.sim.vel, axis=1)
    # The lattice start has every speed exactly v0; the thermalised one does not.
    assert np.all(np.linalg.norm(lattice.sim.vel, axis=1) == pytest.approx(0.1))
    assert speeds.std() > 0
    assert not np.array_equal(env.sim.pos, lattice.sim.pos)


def test_flockenv_exports_flock_v2_lazily():
    assert flockenv.flock_v2 is flock_v2
    assert "flock_v2" in flockenv.__all__


# ------------------------------------------------------------------ config.L
def test_L_reads_the_boxs_longest_side():  # noqa: N802 - the field's name
    assert flock_v1.config().L == 64 == flock_v2.config().L
    assert flock_v1.parallel_env().config.L == 64
    assert FlockEnvConfig(box=(4, 9, 3)).L == 9
    assert FlockEnvConfig(L=8, box=[6, 4, 4]).L == 6  # the given L is ignored, as before
    assert FlockEnvConfig.from_dict({"box": [8, 4, 4], "L": None}).L == 8
    assert flock_v1.config(L=3).L == 3 and FlockEnvConfig(L=5).L == 5
    # L of the config is the env's length (the L of xi / L).
    env = flock_v1.parallel_env(box=[8, 3, 3])
    assert env.config.L == env.length == 8
    # to_dict round-trips.
    cfg = flock_v1.config(box=[12, 4, 3])
    assert FlockEnvConfig.from_dict(cfg.to_dict()) == cfg and cfg.L == 12


@pytest.mark.parametrize("name", sorted(V1_CASES))
def test_flock_v1_episodes_are_bitwise_unchanged(name):
    env = flock_v1.parallel_env(**V1_CASES[name])
    obs_t, rew_t = _episode(env, 20)
    assert (_digest(obs_t), _digest(rew_t)) == V1_DIGESTS[name]


# ----------------------------------------------------------------- Gymnasium
def test_gymnasium_ids_of_every_version():
    assert ENV_IDS == {
        "flockenv/Flock-v0": "flock_v0",
        "flockenv/Flock-v1": "flock_v1",
        "flockenv/Flock-v2": "flock_v2",
    }
    v1 = gym.make("flockenv/Flock-v1", L=3, max_cycles=4)
    v2 = gym.make("flockenv/Flock-v2", L=3, max_cycles=4, warm_start_time=2.0)
    v2_default = gym.make("flockenv/Flock-v2")
    assert v1.unwrapped.par_env.config == flock_v1.config(L=3, max_cycles=4)
    assert v2.unwrapped.par_env.config == flock_v2.config(L=3, max_cycles=4, warm_start_time=2.0)
    assert v2_default.unwrapped.par_env.config == flock_v2.config()
    assert v2_default.unwrapped.par_env.n_birds == 1024
    for env, k in ((v1, 5), (v2, 5)):
        obs, _ = env.reset(seed=0)
        assert obs.shape == (27, k)
        for _ in range(4):
            obs, rew, term, trunc, info = env.step(env.action_space.sample())
        assert trunc and not term and isinstance(rew, float)
    assert v2.unwrapped.par_env.sim.t == pytest.approx(4 * 10 * 0.01)


def test_gymnasium_check_env_passes_on_v2():
    from gymnasium.utils.env_checker import check_env

    check_env(FlockGymEnv(task="flock_v2", L=3, max_cycles=20, warm_start_time=2.0))


def test_gym_view_of_a_task_with_a_config_uses_the_config():
    cfg = flock_v2.config(L=3, warm_start="none")
    env = FlockGymEnv(config=cfg, task="flock_v2")
    assert env.par_env.config == cfg
