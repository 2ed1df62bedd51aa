"""Per-agent infos hold numbers only (clients stack them into arrays and tensors)."""

import numpy as np
import pytest

from flockenv import flock_v0, flock_v1
from flockenv.wrappers.sb3 import FlockVecEnv


def _is_numeric(value) -> bool:
    if isinstance(value, bool | int | float | np.number | np.bool_):
        return True
    return isinstance(value, np.ndarray) and (
        np.issubdtype(value.dtype, np.number) or value.dtype == np.bool_
    )


def _bad(infos) -> dict:
    return {
        (agent, key): type(v).__name__
        for agent, info in infos.items()
        for key, v in info.items()
        if not _is_numeric(v)
    }


def test_the_predicate_refuses_strings_and_objects():
    assert all(_is_numeric(v) for v in (True, 3, 0.5, np.float32(1), np.arange(3), np.ones(2) > 0))
    assert not any(_is_numeric(v) for v in ("team", None, [1.0], np.array(["a"]), {"a": 1}))


@pytest.mark.parametrize("credit", ["team", "difference", "impulse"])
@pytest.mark.parametrize("task", [flock_v0, flock_v1], ids=["flock_v0", "flock_v1"])
@pytest.mark.parametrize("w_ind", [0.0, 0.5], ids=["team_info", "per_bird_info"])
def test_every_info_value_of_reset_and_step_is_a_number(task, credit, w_ind):
    env = task.parallel_env(
        L=3, features=[], max_cycles=3, corr_every=2, credit=credit, w_ind=w_ind
    )
    obs, infos = env.reset(seed=0)
    assert set(infos) == set(env.agents) and _bad(infos) == {}
    keys = set(infos["bird_0"])
    rng = np.random.default_rng(0)
    while env.agents:
        acts = {a: rng.uniform(-0.05, 0.05, 1).astype(np.float32) for a in env.agents}
        obs, rewards, terms, truncs, infos = env.step(acts)
        assert _bad(infos) == {}
        keys |= set(infos["bird_0"])
    assert "credit" not in keys and env.config.credit == credit
    assert ("credit_corr" in keys) == (credit != "team")
    assert ("xi_ratio" in keys) == (task is flock_v1)  # corr_norm="reference"
    assert ("individual_penalty" in keys) == (w_ind > 0)


def test_the_vectorised_team_infos_are_numbers_too():
    # FlockVecEnv's vectorised step builds the team infos of its team-credit flocks in
    # flockenv.env.batch (StepInfos.info); the impulse flock takes its env's step_array.
    cfgs = [{"L": 3, "max_cycles": 3}, {"L": 3, "max_cycles": 3, "credit": "impulse"}]
    venv = FlockVecEnv(cfgs)
    assert 0 not in venv.per_env_flocks and 1 in venv.per_env_flocks
    venv.seed(0)
    venv.reset()
    venv.step(np.zeros((venv.num_envs, 1)))
    team, impulse = venv.last_infos
    venv.close()
    assert _bad({0: team, 1: impulse}) == {}
    own = flock_v0.parallel_env(L=3, max_cycles=3)
    own.reset_array(seed=0)
    *_, own_info = own.step_array(np.zeros(27))
    assert list(team) == list(own_info)  # same keys, same order, no "credit"
