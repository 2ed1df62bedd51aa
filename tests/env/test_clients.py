"""Third-party clients of the PettingZoo API on flock_v1: TorchRL and SuperSuit.

Both are optional (not in the ``dev`` extra): the tests skip without them. TorchRL's
``PettingZooWrapper`` turns every per-agent info into a tensor, so a string there
(``'credit': 'team'`` in earlier releases) fails its construction with
``TypeError: new(): invalid data type 'str'``.
"""

import warnings

import numpy as np
import pytest

from flockenv import flock_v1

KW = dict(box=(3, 3, 3), features=[], max_cycles=20)


@pytest.mark.parametrize("credit", ["team", "difference"])
def test_torchrl_pettingzoo_wrapper_rolls_out(credit):
    pytest.importorskip(
        "torchrl", reason="TorchRL is optional (pip install torchrl 'torch==<installed>')"
    )
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    env = flock_v1.parallel_env(credit=credit, **KW)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="PettingZoo in TorchRL is tested")
        wrapped = PettingZooWrapper(
            env, use_mask=False, categorical_actions=False, seed=0, return_state=False
        )
    td = wrapped.rollout(5)
    assert td.batch_size == (5,)
    nxt = td["next", "bird"]
    assert nxt["observation"].shape == (5, 27, 2)
    assert nxt["reward"].shape == (5, 27, 1)
    info = nxt["info"]
    assert "credit" not in info.keys()
    np.testing.assert_array_equal(info["cycle"][:, 0].numpy(), np.arange(1, 6))
    assert np.isfinite(info["team_reward"].numpy()).all()
    if credit == "difference":
        assert info["credit_corr"].shape == (5, 27, 27)  # every bird sees the (N,) array
    wrapped.close()


@pytest.mark.parametrize("base_class", ["stable_baselines3", "gymnasium"])
def test_supersuit_vector_env_steps(base_class):
    ss = pytest.importorskip(
        "supersuit", reason="SuperSuit is optional (the bench extra: pip install -e '.[bench]')"
    )
    venv = ss.concat_vec_envs_v1(
        ss.pettingzoo_env_to_vec_env_v1(flock_v1.parallel_env(**KW)),
        num_vec_envs=1,
        num_cpus=0,
        base_class=base_class,
    )
    assert venv.num_envs == 27
    zeros = np.zeros((27, 1), dtype=np.float32)
    if base_class == "gymnasium":
        obs, _ = venv.reset(seed=0)
        for _ in range(3):
            obs, rew, term, trunc, infos = venv.step(zeros)
        assert not (term.any() or trunc.any())
    else:
        obs = venv.reset()  # (SuperSuit 3.11's SB3 wrapper has no working seed())
        for _ in range(3):
            obs, rew, dones, infos = venv.step(zeros)
        assert not dones.any()
    assert obs.shape == (27, 2) and rew.shape == (27,)
    assert len(infos) == 27 and infos[0]["cycle"] == 3 and "credit" not in infos[0]
    # Team credit, w_ind = 0: every bird's reward is the team reward of its info.
    np.testing.assert_allclose(rew, [i["team_reward"] for i in infos], rtol=1e-6)
    venv.close()
