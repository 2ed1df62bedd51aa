"""Every docstring example of the env and baseline modules runs (examples that never run rot)."""

import doctest
import importlib

import pytest

MODULES = [
    "flockenv.env.flock",
    "flockenv.env.spaces",
    "flockenv.env.rewards",
    "baselines.controllers",
]


@pytest.mark.parametrize("name", MODULES)
def test_doctests(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0
    assert result.attempted > 0


def test_gym_make_with_module_prefix():
    import gymnasium as gym

    env = gym.make("flockenv.env:flockenv/Flock-v0", L=3)
    assert env.reset(seed=0)[0].shape == (27, 5)
