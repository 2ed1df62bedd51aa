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


def _model(**policy_kwargs):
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
        policy_kwargs={"actor_mask": mask, "net_arch": [16], **policy_kwargs},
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


def test_standardised_inputs_are_the_raw_policy_on_shifted_scaled_observations(tmp_path):
    # (obs - c) / s through the policy equals the unstandardised policy (same weights)
    # on the transformed observations; the constants survive save/load, masks still mask.
    from agents.ctde import MaskedFlatten

    center = [1.0, 1.0, 1.0, 0.0, 0.9, 0.5]
    scale = [0.1, 1.0, 0.2, 0.05, 0.1, 0.3]
    mask = actor_mask(FEATURES, ["nbr_speed", "alignment"])
    model = _model(obs_center=center, obs_scale=scale)
    model.learn(216)
    obs = np.random.default_rng(2).uniform(0.5, 1.5, size=(8, 6)).astype(np.float32)
    x = torch.as_tensor(obs)
    ext = model.policy.pi_features_extractor
    assert isinstance(ext, MaskedFlatten) and ext.standardise
    want = (x - torch.tensor(center)) / torch.tensor(scale) * torch.tensor(mask)
    torch.testing.assert_close(ext(x), want, rtol=0, atol=0)
    other = obs.copy()
    other[:, 4:] = 0.3  # masked for the actor
    a1 = model.predict(obs, deterministic=True)[0]
    np.testing.assert_array_equal(model.predict(other, deterministic=True)[0], a1)
    model.save(tmp_path / "m.zip")
    loaded = PPO.load(tmp_path / "m.zip", device="cpu")
    assert loaded.policy.obs_center == center and loaded.policy.obs_scale == scale
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], a1)


def test_unstandardised_extractor_has_no_constants_so_old_models_load():
    from agents.ctde import MaskedFlatten

    box = spaces.Box(0, 2, (3,), np.float32)
    ext = MaskedFlatten(box, [1, 0, 1])
    assert set(dict(ext.named_buffers())) == {"mask"}
    x = torch.tensor([[0.5, 1.5, 1.25]])
    torch.testing.assert_close(ext(x), torch.tensor([[0.5, 0.0, 1.25]]), rtol=0, atol=0)


@pytest.mark.parametrize(
    "center, scale, match",
    [
        ([0, 0, 0], None, "both or neither"),
        ([0, 0], [1, 1, 1], "obs_center: expected 3"),
        ([0, 0, 0], [1, 0, 1], "obs_scale.*> 0"),
        ([0, float("nan"), 0], [1, 1, 1], "obs_center.*finite"),
    ],
)
def test_bad_standardisation_names_the_field(center, scale, match):
    from agents.ctde import MaskedFlatten

    with pytest.raises(ValueError, match=match):
        MaskedFlatten(spaces.Box(0, 1, (3,), np.float32), [1, 1, 1], center, scale)


def test_snapshot_standardisation_uses_median_and_robust_spread():
    from agents.ctde import snapshot_standardisation

    rng = np.random.default_rng(0)
    a = np.column_stack([rng.normal(1.0, 0.1, 20000), np.ones(20000), rng.integers(7, 8, 20000)])
    a[:10, 2] = 9.0  # an integer column with one dominant value: std fallback
    center, scale = snapshot_standardisation([a[:5000], a[5000:]])
    assert center[0] == pytest.approx(1.0, abs=3e-3)
    assert scale[0] == pytest.approx(0.1, rel=0.03)  # Gaussian: half the 16-84 % range = sd
    assert center[1] == 1.0 and scale[1] == 1.0  # constant column: passes shifted to 0
    assert scale[2] == pytest.approx(a[:, 2].std())


def _sde_model(n_flocks=3):
    configs = [{"L": 3, "max_cycles": 5, "features": FEATURES} for _ in range(n_flocks)]
    venv = FlockVecEnv(configs, seed=0)
    model = PPO(
        MaskedActorPolicy,
        venv,
        n_steps=8,
        n_epochs=1,
        seed=0,
        device="cpu",
        use_sde=True,
        policy_kwargs={"net_arch": [16], "log_std_init": -1.0},
    )
    return model, venv


def test_noise_groups_share_one_exploration_matrix_per_flock():
    model, venv = _sde_model()
    policy = model.policy
    groups = torch.tensor(venv.slot_flocks)
    policy.noise_groups = groups
    policy.reset_noise(venv.num_envs)
    mats = policy.action_dist.exploration_matrices
    assert mats.shape[0] == venv.num_envs
    for s in venv.slices:  # one matrix for all slots of a flock ...
        assert all(torch.equal(mats[s.start], mats[k]) for k in range(s.start, s.stop))
    starts = [s.start for s in venv.slices]  # ... and a different one per flock
    assert not torch.equal(mats[starts[0]], mats[starts[1]])
    assert not torch.equal(mats[starts[1]], mats[starts[2]])
    # The noise of one observation seen by two birds: equal within a flock, not across.
    obs = np.tile(np.random.default_rng(1).uniform(0.5, 1.5, 6), (venv.num_envs, 1))
    with torch.no_grad():
        actions, _, _ = policy(policy.obs_to_tensor(obs.astype(np.float32))[0])
        mean = policy._predict(policy.obs_to_tensor(obs.astype(np.float32))[0], True)
    noise = (actions - mean).numpy().ravel()
    a, b = venv.slices[0], venv.slices[1]
    np.testing.assert_array_equal(noise[a], np.full(a.stop - a.start, noise[a.start]))
    assert noise[a.start] != noise[b.start] and abs(noise[a.start]) > 0
    # Another batch size (SB3's minibatch reset): one matrix per row, as without groups.
    policy.reset_noise(7)
    assert policy.action_dist.exploration_matrices.shape[0] == 7
    rows = policy.action_dist.exploration_matrices
    assert not torch.equal(rows[0], rows[1])
    # Without groups: SB3's gSDE, one matrix per slot.
    policy.noise_groups = None
    policy.reset_noise(venv.num_envs)
    mats = policy.action_dist.exploration_matrices
    assert not torch.equal(mats[0], mats[1])
