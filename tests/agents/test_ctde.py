"""Centralised critic / local actor: masked columns cannot move the action, the critic sees them."""

import numpy as np
import pytest
import torch
from gymnasium import spaces
from stable_baselines3 import PPO

from agents.ctde import MaskedActorPolicy, actor_mask, column_mask
from flockenv.wrappers.sb3 import FlockVecEnv

FEATURES = ["nbr_speed", "alignment", "mean_speed", "polarization"]


def test_actor_and_critic_mask_columns():
    assert actor_mask(FEATURES, None) == [1.0] * 6
    assert actor_mask(FEATURES, ["alignment"]) == [1, 1, 0, 1, 0, 0]
    with pytest.raises(ValueError, match="time"):
        actor_mask(FEATURES, ["time"])
    assert column_mask(FEATURES, ["mean_speed", "polarization"], "c") == [0, 0, 0, 0, 1, 1]
    with pytest.raises(ValueError, match="critic_features"):
        column_mask(FEATURES, ["xi"], "critic_features")


def test_global_critic_ignores_local_columns():
    venv = FlockVecEnv([{"L": 3, "max_cycles": 5, "features": FEATURES}], seed=0)
    model = PPO(
        MaskedActorPolicy,
        venv,
        n_steps=8,
        batch_size=54,
        n_epochs=1,
        seed=0,
        device="cpu",
        policy_kwargs={"critic_mask": column_mask(FEATURES, ["mean_speed"], "c")},
    )
    model.learn(216)
    obs = np.random.default_rng(1).uniform(0.5, 1.5, size=(16, 6)).astype(np.float32)
    other = obs.copy()
    other[:, :4] = 0.7  # every column but mean_speed and polarization
    other[:, 5] = 0.2  # polarization: masked too
    with torch.no_grad():
        v1 = model.policy.predict_values(model.policy.obs_to_tensor(obs)[0])
        v2 = model.policy.predict_values(model.policy.obs_to_tensor(other)[0])
    torch.testing.assert_close(v1, v2, rtol=0, atol=0)
    assert (
        model.predict(obs, deterministic=True)[0].tolist()
        != model.predict(other, deterministic=True)[0].tolist()
    )


def _model(tmp_path=None):
    venv = FlockVecEnv([{"L": 3, "max_cycles": 5, "features": FEATURES, "a_max": 0.5}], seed=0)
    mask = actor_mask(FEATURES, ["nbr_speed", "alignment"])
    return PPO(
        MaskedActorPolicy,
        venv,
        n_steps=8,
        batch_size=54,
        n_epochs=1,
        seed=0,
        device="cpu",
        policy_kwargs={"actor_mask": mask, "net_arch": [16]},
    )


def test_masked_columns_do_not_change_the_action_but_change_the_value(tmp_path):
    model = _model()
    model.learn(216)  # parameters move away from their initial values
    rng = np.random.default_rng(0)
    obs = rng.uniform(0.5, 1.5, size=(32, 6)).astype(np.float32)
    other = obs.copy()
    other[:, 4:] = rng.uniform(0, 1, size=(32, 2))  # mean_speed, polarization
    a1, _ = model.predict(obs, deterministic=True)
    a2, _ = model.predict(other, deterministic=True)
    np.testing.assert_array_equal(a1, a2)
    o1, o2 = (model.policy.obs_to_tensor(x)[0] for x in (obs, other))
    with torch.no_grad():
        v1, v2 = model.policy.predict_values(o1), model.policy.predict_values(o2)
    assert not torch.equal(v1, v2)
    visible = obs.copy()
    visible[:, 2] += 0.3  # nbr_speed is seen by the actor
    assert not np.array_equal(model.predict(visible, deterministic=True)[0], a1)

    model.save(tmp_path / "m.zip")
    loaded = PPO.load(tmp_path / "m.zip", device="cpu")
    assert isinstance(loaded.policy, MaskedActorPolicy)
    assert loaded.policy.actor_mask == model.policy.actor_mask
    np.testing.assert_array_equal(loaded.predict(other, deterministic=True)[0], a1)


def test_mask_length_is_checked():
    box = spaces.Box(0, 1, (4,), np.float32)
    from agents.ctde import MaskedFlatten

    with pytest.raises(ValueError, match="4 entries"):
        MaskedFlatten(box, [1, 1])
