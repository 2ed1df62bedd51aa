"""Inputs a newcomer gives the env: numpy seeds, negative seeds, None actions, (N, 1) actions."""

import warnings

import gymnasium
import numpy as np
import pytest

import flockenv.env  # noqa: F401 - registers flockenv/Flock-v0
from flockenv import flock_v0


def _env(**kw):
    return flock_v0.parallel_env(L=3, max_cycles=5, **kw)


def test_a_numpy_integer_seed_equals_the_python_int_seed():
    a, _ = _env().reset_array(seed=np.int64(7))
    b, _ = _env().reset_array(seed=7)
    np.testing.assert_array_equal(a, b)
    g = gymnasium.make("flockenv/Flock-v0", L=3, max_cycles=5)
    obs, _ = g.reset(seed=np.int64(7))
    np.testing.assert_array_equal(obs, b)


@pytest.mark.parametrize("seed", [-1, 1.5, "3", True])
def test_bad_seeds_name_the_value(seed):
    with pytest.raises(ValueError, match=r"seed="):
        _env().reset(seed=seed)
    g = gymnasium.make("flockenv/Flock-v0", L=3, max_cycles=5)
    with pytest.raises(ValueError, match=r"seed="):
        g.reset(seed=seed)


def test_a_none_action_is_reported_as_none_not_as_nan():
    env = _env()
    env.reset(seed=0)
    actions = {a: np.zeros(1) for a in env.agents}
    actions["bird_3"] = None
    with pytest.raises(ValueError, match=r"bird_3 is None"):
        env.step(actions)
    forces = [0.0] * env.n_birds
    forces[2] = None
    with pytest.raises(ValueError, match=r"bird_2 is None"):
        env.step_array(forces)
    with pytest.raises(ValueError, match=r"got None"):
        env.step_array(None)


def test_the_gym_view_takes_the_same_action_shapes_as_step_array():
    g = gymnasium.make("flockenv/Flock-v0", L=3, max_cycles=5).unwrapped
    g.reset(seed=1)
    a = g.step(np.zeros(27))
    g.reset(seed=1)
    b = g.step(np.zeros((27, 1)))
    np.testing.assert_array_equal(a[0], b[0])
    assert a[1] == b[1]
    with pytest.raises(ValueError, match=r"expected shape \(27,\) or \(27, 1\)"):
        g.step(np.zeros(26))


def test_human_rendering_without_a_display_says_so_instead_of_doing_nothing(monkeypatch, caplog):
    import flockenv.env.render as render

    monkeypatch.setattr(render, "_interactive_backend", lambda: False)
    env = _env(render_mode="human")
    env.reset(seed=0)
    with caplog.at_level("WARNING", logger="flockenv.env"), warnings.catch_warnings():
        warnings.simplefilter("error")  # a log line, not a warning: conformance checks pass
        assert env.render() is None
        env.render()
    said = [r for r in caplog.records if "rgb_array" in r.getMessage()]
    assert len(said) == 1  # once per env, not once per frame
