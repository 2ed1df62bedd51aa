"""Baseline controllers: the paper's laws through the env reproduce the engine's built-in laws."""

import numpy as np
import pytest

from baselines import (
    LinearController,
    MarginalController,
    QuarticController,
    ZeroController,
    make_controller,
)
from flockenv.env import parallel_env
from flockenv.sim import SimConfig, Simulation


def drive(controller, steps, seed=3, **kw):
    env = parallel_env(obs_dtype="float64", features=(), **kw)
    obs, _ = env.reset_array(seed=seed)
    for _ in range(steps):
        obs, *_ = env.step_array(controller(obs))
    return env


def test_linear_through_env_is_the_builtin_law_bit_for_bit():
    # substeps = 1, same seed: identical trajectory (not just close).
    kw = dict(L=4, T=0.05, init="random")
    env = drive(LinearController(g=0.3), 300, **kw)
    ref = Simulation(SimConfig(control="linear", g=0.3, **kw), seed=3).step(300)
    np.testing.assert_array_equal(env.sim.vel, ref.vel)
    np.testing.assert_array_equal(env.sim.pos, ref.pos)


def test_linear_bit_for_bit_through_the_dict_api():
    env = parallel_env(L=3, T=0.05, obs_dtype="float64", features=())
    obs, _ = env.reset(seed=9)
    ctl = LinearController(g=1.0)
    for _ in range(100):
        agents = env.agents
        acts = ctl(np.stack([obs[a] for a in agents]))
        obs, *_ = env.step(dict(zip(agents, acts, strict=True)))
    ref = Simulation(SimConfig(L=3, control="linear", g=1.0, T=0.05), seed=9).step(100)
    np.testing.assert_array_equal(env.sim.vel, ref.vel)


@pytest.mark.parametrize(
    "controller, law",
    [
        (LinearController(g=0.2, v0=1.3), dict(control="linear", g=0.2)),
        (MarginalController(lam=0.7, v0=1.3), dict(control="marginal", lam=0.7)),
        (QuarticController(g=0.4, v0=1.3), dict(control="quartic", g=0.4)),
        (ZeroController(), dict(control="none")),
    ],
    ids=["linear", "marginal", "quartic", "zero"],
)
def test_every_law_matches_the_engine_with_heterogeneous_v0(controller, law):
    # v0 != 1 and per-bird v0_i: the normalised observations cost one rounding per step.
    kw = dict(L=4, T=0.05, v0=1.3, v0_spread=0.1, init="random")
    env = drive(controller, 200, **kw)
    ref = Simulation(SimConfig(**law, **kw), seed=3).step(200)
    np.testing.assert_allclose(env.sim.vel, ref.vel, rtol=0, atol=1e-11)


def test_float32_observations_stay_close_to_the_builtin_law():
    env = parallel_env(L=4, T=0.05)
    obs, _ = env.reset_array(seed=1)
    ctl = MarginalController(lam=1.0)
    for _ in range(100):
        obs, *_ = env.step_array(ctl(obs))
    ref = Simulation(SimConfig(L=4, control="marginal", T=0.05), seed=1).step(100)
    np.testing.assert_allclose(env.sim.vel, ref.vel, atol=1e-5)


def test_actions_stay_in_the_action_space():
    env = parallel_env(L=4, T=0.05, init="random", a_max=5.0)
    obs, _ = env.reset_array(seed=0)
    space = env.action_space("bird_0")
    for ctl in (
        LinearController(1.0),
        MarginalController(0.1),
        QuarticController(0.1),
        ZeroController(),
    ):
        a = np.clip(ctl(obs), -5.0, 5.0).astype(np.float32)
        assert a.shape == (64, 1)
        assert all(space.contains(row) for row in a)


def test_formulas_on_observations():
    # u = |v|/v0_i, r = v0_i/v0: f is the paper's force at |v| = u v0 r.
    obs = np.array([[1.2, 1.0], [0.8, 1.0], [1.0, 1.1]])
    v0 = 2.0
    speed, v0i = obs[:, 0] * v0 * obs[:, 1], v0 * obs[:, 1]
    np.testing.assert_allclose(LinearController(0.5, v0)(obs)[:, 0], 2 * 0.5 * (v0i - speed))
    np.testing.assert_allclose(
        MarginalController(0.3, v0)(obs)[:, 0], 8 * 0.3 / v0i**6 * speed * (v0i**2 - speed**2) ** 3
    )
    np.testing.assert_allclose(
        QuarticController(0.4, v0)(obs)[:, 0], 0.4 / v0i**2 * speed * (v0i**2 - speed**2)
    )
    assert np.all(ZeroController()(obs) == 0)
    # The marginal force is flat at v0 (zero curvature) and asymmetric (weaker below v0).
    m = MarginalController(1.0)
    up, down = m(np.array([[1.1, 1.0]]))[0, 0], m(np.array([[0.9, 1.0]]))[0, 0]
    assert up < 0 < down and abs(down) < abs(up)
    with pytest.raises(ValueError, match="shape"):
        LinearController(1.0)(np.ones(3))


def test_linear_control_holds_the_mean_speed_on_the_env():
    env = parallel_env(L=4, T=0.01, features=(), max_cycles=3000)
    obs, _ = env.reset_array(seed=0)
    ctl, s = LinearController(g=1.0), []
    for _ in range(3000):
        obs, _, _, _, info = env.step_array(ctl(obs))
        s.append(info["s_over_v0"])
    # Eq. (6): std(s) = sqrt(T / (2 N g)) = 0.0088 at N = 64; the mean sits at v0 within it.
    assert abs(np.mean(s[1000:]) - 1.0) < 0.01
    assert np.std(s[1000:]) < 0.02


def test_make_controller_validates():
    assert isinstance(make_controller({"name": "marginal", "lam": 0.1}), MarginalController)
    assert isinstance(make_controller({"name": "zero"}), ZeroController)
    with pytest.raises(ValueError, match="name"):
        make_controller({"name": "pid"})
    with pytest.raises(ValueError, match="unknown"):
        make_controller({"name": "linear", "g": 1.0, "lam": 2.0})
    with pytest.raises(ValueError, match="missing"):
        make_controller({"name": "linear"})
    with pytest.raises(ValueError, match="g"):
        LinearController(g=-1.0)


def test_controllers_stack_bitwise_and_a_subclass_with_its_own_call_does_not():
    # The built-in laws' stacked forces (one pass over several flocks, per-bird
    # parameters) are bitwise each controller's own call; a subclass that replaces
    # __call__ without a law or stack_forces of its own is not stacked.
    from baselines.controllers import (
        LinearController,
        MarginalController,
        QuarticController,
        SpeedController,
        ZeroController,
    )
    from flockenv.rollout import stack_key

    rng = np.random.default_rng(5)
    obs = [
        np.column_stack([rng.uniform(0.5, 1.5, n), rng.uniform(0.9, 1.1, n)]) for n in (27, 5, 64)
    ]
    obs[1] = obs[1].astype(np.float32)
    for cls, values in (
        (LinearController, (0.1, 0.3, 1.0)),
        (MarginalController, (0.01, 0.1, 3.0)),
        (QuarticController, (0.05, 0.2, 0.7)),
    ):
        ctrls = [cls(v, v0=0.1) for v in values]
        assert len({stack_key(c) for c in ctrls}) == 1
        got = ctrls[0].stack_forces(ctrls, obs)
        for c, o, f in zip(ctrls, obs, got, strict=True):
            assert f.shape == (len(o), 1) and f.dtype == np.float64
            np.testing.assert_array_equal(f, c(o))
    assert stack_key(LinearController(0.1, v0=0.1)) != stack_key(LinearController(0.1, v0=0.2))
    zero = ZeroController()
    assert [f.shape for f in zero.stack_forces([zero] * 3, obs)] == [(27, 1), (5, 1), (64, 1)]

    class Custom(SpeedController):
        def __call__(self, obs):
            return np.ones((len(obs), 1))

    assert stack_key(Custom()) is None
