"""``reset(options=...)``: known keys work, unknown keys raise instead of being ignored."""

import numpy as np
import pytest

from flockenv.env import parallel_env
from flockenv.env.flock import RESET_OPTIONS
from flockenv.sim import SimConfig, Simulation


def test_unknown_option_key_raises_naming_it_and_the_valid_ones():
    env = parallel_env(L=3)
    with pytest.raises(ValueError, match="snapshot_idx") as err:
        env.reset(seed=0, options={"snapshot_idx": 1})
    for key in RESET_OPTIONS:
        assert repr(key) in str(err.value)
    with pytest.raises(ValueError, match=r"\['seed', 'stat'\]"):
        env.reset_array(seed=0, options={"stat": None, "seed": 3})


def test_a_rejected_reset_leaves_the_episode_alone():
    env = parallel_env(L=3, max_cycles=10)
    env.reset(seed=0)
    env.step_array(np.zeros(27))
    sim, pos = env.sim, np.array(env.sim.pos)
    with pytest.raises(ValueError, match="unknown option"):
        env.reset(seed=1, options={"state ": None})
    assert env.sim is sim and np.array_equal(env.sim.pos, pos)
    env.step_array(np.zeros(27))  # the episode goes on


def test_valid_keys_and_the_pettingzoo_probe_still_work():
    env = parallel_env(L=3)
    state = Simulation(SimConfig(L=3, control="external", init="random"), seed=4).get_state()
    env.reset(seed=0, options={"state": state})
    np.testing.assert_array_equal(env.sim.pos, state.pos)
    env.reset(seed=0, options={})
    env.reset(seed=0, options=None)
    # PettingZoo's api_test / parallel_api_test probe reset with {"options": 1}.
    obs, _ = env.reset(seed=0, options={"options": 1})
    assert len(obs) == 27
