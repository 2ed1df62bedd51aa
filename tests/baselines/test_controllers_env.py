"""Controllers bound to the env: built from its v0, and refused on an env of another v0."""

import numpy as np
import pytest

from baselines import (
    LinearController,
    MarginalController,
    QuarticController,
    ZeroController,
    check_controller,
    env_v0,
    make_controller,
)
from flockenv import flock_v0, flock_v1
from flockenv.rollout import run_episode, run_episodes_batched

# flock_v1's v0 = 0.1 on a small flock; v0_spread > 0 so that the ref_speed column matters.
KW = dict(box=(3, 3, 3), features=[], max_cycles=4, v0_spread=0.1, obs_dtype="float64")


def _linear(speed, v0i):
    return 2 * 0.3 * (v0i - speed)


def _marginal(speed, v0i):
    return 8 * 0.7 * speed * (v0i**2 - speed**2) ** 3 / v0i**6


def _quartic(speed, v0i):
    return 0.4 * speed * (v0i**2 - speed**2) / v0i**2


LAWS = {
    "linear": ({"name": "linear", "g": 0.3}, _linear),
    "marginal": ({"name": "marginal", "lam": 0.7}, _marginal),
    "quartic": ({"name": "quartic", "g": 0.4}, _quartic),
    "zero": ({"name": "zero"}, lambda speed, v0i: np.zeros_like(speed)),
}


@pytest.mark.parametrize("name", sorted(LAWS))
def test_each_baseline_on_flock_v1_is_its_law_at_the_env_v0(name):
    spec, law = LAWS[name]
    env = flock_v1.parallel_env(**KW)
    assert env.config.v0 == 0.1
    ctl = make_controller(spec, env=env)
    assert repr(ctl) == repr(
        type(ctl).for_env(env, **{k: v for k, v in spec.items() if k != "name"})
    )
    obs, _ = env.reset(seed=0)
    unbound = make_controller(spec)  # v0 = 1: flock_v0's default
    for k in range(3):  # the PettingZoo dict loop of a user; the reset has |v_i| = v0_i
        agents = list(env.agents)
        o = np.stack([obs[a] for a in agents])
        force = ctl(o)
        # The law from the env's true state, not from the observations.
        speed, v0i = np.linalg.norm(env.sim.vel, axis=1), np.asarray(env.sim.v0)
        want = law(speed, v0i)
        np.testing.assert_allclose(force[:, 0], want, rtol=1e-9, atol=1e-15)
        if name != "zero" and k > 0:
            assert np.abs(want).max() > 0  # the check is not vacuous
            # The controller built for v0 = 1 gets this wrong (the bug this API closes).
            assert not np.allclose(unbound(o)[:, 0], want, rtol=1e-3, atol=0)
        obs, *_ = env.step({a: force[i] for i, a in enumerate(agents)})


def test_env_v0_reads_every_form_of_the_env():
    par = flock_v1.parallel_env(**KW)
    assert env_v0(par) == 0.1
    assert env_v0(flock_v1.env(**KW)) == 0.1  # AEC with the order-enforcing wrapper
    assert env_v0(flock_v1.raw_env(**KW)) == 0.1
    assert env_v0(flock_v1.config(**KW)) == 0.1
    assert env_v0(flock_v0.parallel_env(L=3, features=[])) == 1.0
    with pytest.raises(TypeError, match="FlockEnvConfig.*v0="):
        env_v0({"v0": 0.1})
    with pytest.raises(TypeError, match="env"):
        make_controller({"name": "linear", "g": 0.1}, env=object())


def test_for_env_binds_every_controller():
    cfg = flock_v1.config(**KW)
    assert LinearController.for_env(cfg, g=0.1).v0 == 0.1
    assert MarginalController.for_env(cfg, lam=0.2).v0 == 0.1
    assert QuarticController.for_env(cfg, g=0.1).v0 == 0.1
    assert ZeroController.for_env(cfg).v0 is None  # f = 0 at every v0
    with pytest.raises(TypeError):
        ZeroController.for_env(object())
    with pytest.raises(ValueError, match="g="):
        LinearController.for_env(cfg, g=-1.0)


def test_mismatched_v0_is_refused_with_both_values_and_the_fix():
    env = flock_v1.parallel_env(**KW)
    ctl = make_controller({"name": "linear", "g": 0.1})
    assert ctl.v0 == 1.0  # backward compatible default (flock_v0)
    msg = (
        "controller LinearController(g=0.1, v0=1) acts for v0 = 1 but the env has v0 = 0.1; "
        "build it with make_controller(spec, env=env)"
    )
    with pytest.raises(ValueError) as exc:
        check_controller(ctl, env)
    assert str(exc.value) == msg
    with pytest.raises(ValueError, match="v0 = 1 but the env has v0 = 0.1"):
        check_controller(MarginalController(0.1), flock_v1.env(**KW))
    # Matching controllers, the zero law and policies without a v0 pass.
    check_controller(make_controller({"name": "linear", "g": 0.1}, env=env), env)
    check_controller(LinearController(0.1, v0=0.1), env)
    check_controller(ZeroController(), env)
    check_controller(lambda obs: np.zeros((len(obs), 1)), env)
    check_controller(ctl, flock_v0.parallel_env(L=3, features=[]))


def test_make_controller_refuses_env_and_another_v0():
    env = flock_v1.parallel_env(**KW)
    spec = {"name": "marginal", "lam": 0.1}
    with pytest.raises(ValueError, match=r"v0=1 but the env has v0 = 0\.1; pass env=env"):
        make_controller(spec, v0=1.0, env=env)
    with pytest.raises(ValueError, match="v0=1 but the env"):
        make_controller({"name": "zero"}, v0=1.0, env=env)
    assert make_controller(spec, v0=0.1, env=env).v0 == 0.1  # agreeing values are fine
    assert make_controller(spec, 2.0).v0 == 2.0  # positional v0, as before


def test_the_episode_loops_refuse_a_controller_of_another_v0():
    env = flock_v1.parallel_env(**KW)
    wrong = make_controller({"name": "linear", "g": 0.1})
    with pytest.raises(ValueError, match="acts for v0 = 1 but the env has v0 = 0.1"):
        run_episode(wrong, env, seed=0)
    assert env.sim is None  # refused before the reset: nothing ran
    right = make_controller({"name": "linear", "g": 0.1}, env=env)
    envs = [flock_v1.parallel_env(**KW), flock_v1.parallel_env(**KW)]
    with pytest.raises(ValueError, match=r"policies\[1\] on envs\[1\]: controller"):
        run_episodes_batched([right, wrong], envs, [0, 1])
    # The bound controller runs, and the check does not change the episode.
    a = run_episode(right, env, seed=3)
    b = run_episode(lambda obs: right(obs), flock_v1.parallel_env(**KW), seed=3)
    assert a == b and a["steps"] == 4


def test_a_loaded_baseline_is_checked_too():
    from agents.policies import load_policy

    env = flock_v1.parallel_env(**KW)
    with pytest.raises(ValueError, match="LinearController.*v0 = 0.1"):
        run_episode(load_policy("baseline:linear:g=0.1"), env, seed=0)
    assert run_episode(load_policy("baseline:linear:g=0.1", v0=0.1), env, seed=0)["steps"] == 4
